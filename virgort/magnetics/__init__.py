"""Magnetic proximity sensing: the field model, obstacles, the inverse and design tools.

Pure numpy; imports nothing from the runtime, transports, simulation or CLI.
Frames: the sensor (body) frame has x forward, y left, z up, origin at the
magnetometer's nominal position midway between the magnets. SI units: m, rad, T.

Public API (the names other modules may rely on):
- charge_model.prism_field(points, center, dims, magnetization, rotation=None) -> B
- catalog.MagnetSpec, catalog.CATALOG, catalog.get_magnet(name), catalog.load_catalog(path)
- assembly.SensorAssembly(magnet, separation_m, br_T, misalignment_rad, sensor_offset)
    .field(points) -> B of the assembly itself at points (N,3) in the body frame
- obstacles.wall_distortion(assembly, distance_m, alpha_rad) -> (3,) ΔB at the sensor
    (distance_m: perpendicular, from the body origin; alpha: bearing of the wall normal)
- obstacles.box_distortion(assembly, center_xy, size_m, yaw_rad) -> (3,) ΔB at the sensor
    (cube at sensor height; obstacles.box_geometry gives its D = distance to the nearest
    surface point and α; raises obstacles.GeometryError if the sensor is inside)
- obstacles.source_field(assembly, rel_xy, rel_yaw) -> (3,) field of another robot's
    assembly (described by `assembly`) at our sensor, body frame
- inverse.approach_angle(dB) -> rad; inverse.distance_from_magnitude(mag_T, k, n) -> m;
    inverse.locate(dB, k, n) -> (x, y); k in T·m^n (inverse.k_si converts µT·cm^n)
- design.wall_sweep / evaluate / optimize; calibrate.run_calibration; plots (matplotlib,
    lazily imported, CLI only). See docs/magnetics.md.
"""
