//! Bullet-based contact simulator: robot, environment, person and F/T sensor.
