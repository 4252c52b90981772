// Thin C++ shim over Bullet (double precision): one dynamic tool body, static boxes, stepping and
// contact readout. All the simulation logic lives in Rust.
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "rust/cxx.h"

class btDefaultCollisionConfiguration;
class btCollisionDispatcher;
class btBroadphaseInterface;
class btSequentialImpulseConstraintSolver;
class btDiscreteDynamicsWorld;
class btCollisionShape;
class btCompoundShape;
class btRigidBody;

namespace comanip_sim {

struct BodyState;
struct ContactReadout;

class World {
 public:
  explicit World(std::array<double, 3> gravity);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  void add_static_box(std::array<double, 3> half_extents, std::array<double, 3> position,
                      std::array<double, 4> orientation, double friction, double stiffness,
                      double damping);
  void add_tool_sphere(std::array<double, 3> offset, double radius);
  void add_tool_capsule(std::array<double, 3> offset, double radius, double length);
  void create_tool(double mass, std::array<double, 3> inertia, std::array<double, 3> position,
                   std::array<double, 4> orientation, double friction);
  void apply_tool_wrench(std::array<double, 3> force, std::array<double, 3> torque);
  void step(double dt);
  BodyState tool_state() const;
  ContactReadout contact(double dt) const;

 private:
  std::unique_ptr<btDefaultCollisionConfiguration> config_;
  std::unique_ptr<btCollisionDispatcher> dispatcher_;
  std::unique_ptr<btBroadphaseInterface> broadphase_;
  std::unique_ptr<btSequentialImpulseConstraintSolver> solver_;
  std::unique_ptr<btDiscreteDynamicsWorld> world_;
  std::vector<std::unique_ptr<btCollisionShape>> shapes_;
  std::vector<std::unique_ptr<btRigidBody>> statics_;
  std::unique_ptr<btCompoundShape> tool_shape_;
  std::unique_ptr<btRigidBody> tool_;
};

std::unique_ptr<World> new_world(std::array<double, 3> gravity);

}  // namespace comanip_sim
