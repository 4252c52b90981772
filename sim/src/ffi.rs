//! The cxx bridge to the C++ shim over Bullet, and a safe wrapper around it.
//!
//! Only this module touches FFI. The wrapper exposes the handful of operations the simulator
//! needs: static boxes, one dynamic tool body made of spheres and capsules, a wrench, a step
//! and the contact readout (sum of `getAppliedImpulse() / dt` over the tool's manifold points).
#![allow(unsafe_code)]

#[cxx::bridge(namespace = "comanip_sim")]
mod bridge {
    /// Pose and twist of the tool body's centre of mass, world frame.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    struct BodyState {
        position: [f64; 3],
        orientation: [f64; 4],
        linear_velocity: [f64; 3],
        angular_velocity: [f64; 3],
    }

    /// Contact wrench on the tool from the last step (world frame, torque about the centre of mass).
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    struct ContactReadout {
        force: [f64; 3],
        torque: [f64; 3],
        points: u32,
        max_penetration: f64,
    }

    unsafe extern "C++" {
        include!("comanip-sim/cpp/shim.h");

        type World;

        fn new_world(gravity: [f64; 3]) -> UniquePtr<World>;
        fn add_static_box(
            self: Pin<&mut World>,
            half_extents: [f64; 3],
            position: [f64; 3],
            orientation: [f64; 4],
            friction: f64,
            stiffness: f64,
            damping: f64,
        );
        fn add_tool_sphere(self: Pin<&mut World>, offset: [f64; 3], radius: f64);
        fn add_tool_capsule(self: Pin<&mut World>, offset: [f64; 3], radius: f64, length: f64);
        fn create_tool(
            self: Pin<&mut World>,
            mass: f64,
            inertia: [f64; 3],
            position: [f64; 3],
            orientation: [f64; 4],
            friction: f64,
        );
        fn apply_tool_wrench(self: Pin<&mut World>, force: [f64; 3], torque: [f64; 3]);
        fn step(self: Pin<&mut World>, dt: f64);
        fn tool_state(self: &World) -> BodyState;
        fn contact(self: &World, dt: f64) -> ContactReadout;
    }
}

pub(crate) use bridge::{BodyState, ContactReadout};

// SAFETY: a `World` owns every Bullet object it uses (configuration, dispatcher, solver, shapes,
// bodies) and shares none with another world; moving it to another thread is sound. It is not
// `Sync`: all mutation goes through `Pin<&mut World>`.
unsafe impl Send for bridge::World {}

/// Error creating the Bullet world.
#[derive(Debug, thiserror::Error)]
#[error("Bullet world could not be created")]
pub(crate) struct WorldCreation;

/// Owned Bullet world with one tool body.
pub(crate) struct BulletWorld {
    inner: cxx::UniquePtr<bridge::World>,
}

impl BulletWorld {
    pub(crate) fn new(gravity: [f64; 3]) -> Result<Self, WorldCreation> {
        let inner = bridge::new_world(gravity);
        if inner.is_null() {
            return Err(WorldCreation);
        }
        Ok(Self { inner })
    }

    fn pin(&mut self) -> std::pin::Pin<&mut bridge::World> {
        // Not null: checked in `new`, never reset afterwards.
        self.inner.pin_mut()
    }

    /// A static box; `stiffness` in N/m and `damping` in Ns/m apply per contact point.
    pub(crate) fn add_static_box(
        &mut self,
        half_extents: [f64; 3],
        position: [f64; 3],
        orientation: [f64; 4],
        friction: f64,
        stiffness: f64,
        damping: f64,
    ) {
        self.pin()
            .add_static_box(half_extents, position, orientation, friction, stiffness, damping);
    }

    pub(crate) fn add_tool_sphere(&mut self, offset: [f64; 3], radius: f64) {
        self.pin().add_tool_sphere(offset, radius);
    }

    pub(crate) fn add_tool_capsule(&mut self, offset: [f64; 3], radius: f64, length: f64) {
        self.pin().add_tool_capsule(offset, radius, length);
    }

    pub(crate) fn create_tool(
        &mut self,
        mass: f64,
        inertia: [f64; 3],
        position: [f64; 3],
        orientation: [f64; 4],
        friction: f64,
    ) {
        self.pin()
            .create_tool(mass, inertia, position, orientation, friction);
    }

    pub(crate) fn apply_tool_wrench(&mut self, force: [f64; 3], torque: [f64; 3]) {
        self.pin().apply_tool_wrench(force, torque);
    }

    pub(crate) fn step(&mut self, dt: f64) {
        self.pin().step(dt);
    }

    pub(crate) fn tool_state(&self) -> BodyState {
        self.inner.as_ref().map(|w| w.tool_state()).unwrap_or_default()
    }

    pub(crate) fn contact(&self, dt: f64) -> ContactReadout {
        self.inner.as_ref().map(|w| w.contact(dt)).unwrap_or_default()
    }
}
