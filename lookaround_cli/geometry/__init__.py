"""lookaround_cli.geometry: camera model, SE(3), TF trees and interpolation, back-projection."""
