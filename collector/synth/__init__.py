"""The synthetic mocap studio: a procedural sword fighter, its opponent's blade, and the
files a Vicon studio would have written of them (C3D markers with faults, BVH, ground truth).

Entry points: :func:`collector.synth.fighter.generate_clips` (ground-truth clips as a Python
API) and :func:`collector.synth.studio.write_studio` (the files, as ``touche synth-mocap``).
"""
