# One step of an impedance plan: the admittance the driver renders during this step.
# Force reference f_r in N and N m, in the control frame (eq. 4).
geometry_msgs/Wrench force_reference
# Virtual mass per axis (x, y, z, rx, ry, rz): kg, and kg m^2 for rotations.
float64[6] mass
# Virtual damping per axis: N s/m, and N m s/rad for rotations.
float64[6] damping
