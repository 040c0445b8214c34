"""Headless indoor simulator on Open3D's ``RaycastingScene`` (issue 3).

Modules (one job each):

* ``styles``: style families (``source``, ``target``, ``shifted``, ``mild``, ``plain``, and the
  view-dependent ``viewdep-source`` / ``viewdep-target``): palettes, textures, templates, lighting,
  camera, sensor noise, view-dependent appearance.
* ``mesh``, ``templates``, ``layout``, ``generator``: primitives, furniture part templates, floor
  plans, and :func:`generator.generate_apartment`.
* ``scene``, ``ply``, ``user_mesh``: the :class:`scene.Scene` and its folder format; user meshes
  (PLY/OBJ/glTF/GLB with labels) via :func:`user_mesh.load_user_mesh`.
* ``navigation``: ground-truth navigable floor (:class:`navigation.NavGrid`).
* ``materials``, ``renderer``, ``noise``: textures, the ray-cast RGB-D + labels renderer, sensor noise.
* ``agent``, ``simulator``, ``env``: the cylinder robot, the simulator, the gymnasium env.
* ``recorder``: writing runs as robot logs (ROS 2 MCAP bag or dataset) and test sets; the driving is
  :mod:`lookaround_cli.policy.record`'s (``sim`` never imports ``policy``).
* ``photo_views``: photo-like views (eye height, front or three-quarter, untruncated, unoccluded), the
  view-dependent family's detector pretraining data.
* ``topdown``, ``pictures``: pictures for people.
"""
