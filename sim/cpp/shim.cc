#include "comanip-sim/cpp/shim.h"

#include <btBulletDynamicsCommon.h>

#include "comanip-sim/src/ffi.rs.h"

static_assert(sizeof(btScalar) == sizeof(double),
              "the shim must be compiled with -DBT_USE_DOUBLE_PRECISION (pkg-config bullet-float64)");

namespace comanip_sim {
namespace {

btVector3 vec(const std::array<double, 3>& a) { return btVector3(a[0], a[1], a[2]); }
btQuaternion quat(const std::array<double, 4>& q) { return btQuaternion(q[0], q[1], q[2], q[3]); }
std::array<double, 3> arr(const btVector3& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

World::World(std::array<double, 3> gravity)
    : config_(new btDefaultCollisionConfiguration()),
      dispatcher_(new btCollisionDispatcher(config_.get())),
      broadphase_(new btDbvtBroadphase()),
      solver_(new btSequentialImpulseConstraintSolver()),
      world_(new btDiscreteDynamicsWorld(dispatcher_.get(), broadphase_.get(), solver_.get(),
                                         config_.get())),
      tool_shape_(new btCompoundShape()) {
  world_->setGravity(vec(gravity));
  btContactSolverInfo& info = world_->getSolverInfo();
  // Both friction directions, so friction is isotropic and both lateral impulses are written back.
  info.m_solverMode |= SOLVER_USE_2_FRICTION_DIRECTIONS;
  // No split impulse: the contact stays a pure spring-damper (erp/cfm from k, d).
  info.m_splitImpulse = 0;
  info.m_numIterations = 20;
}

World::~World() {
  if (tool_) world_->removeRigidBody(tool_.get());
  for (auto& body : statics_) world_->removeRigidBody(body.get());
}

void World::add_static_box(std::array<double, 3> half_extents, std::array<double, 3> position,
                           std::array<double, 4> orientation, double friction, double stiffness,
                           double damping) {
  auto shape = std::make_unique<btBoxShape>(vec(half_extents));
  shape->setMargin(0.0005);
  btTransform pose(quat(orientation), vec(position));
  btRigidBody::btRigidBodyConstructionInfo ci(0.0, nullptr, shape.get(), btVector3(0, 0, 0));
  ci.m_startWorldTransform = pose;
  ci.m_friction = friction;
  ci.m_restitution = 0.0;
  auto body = std::make_unique<btRigidBody>(ci);
  body->setContactStiffnessAndDamping(stiffness, damping);
  world_->addRigidBody(body.get());
  shapes_.push_back(std::move(shape));
  statics_.push_back(std::move(body));
}

void World::add_tool_sphere(std::array<double, 3> offset, double radius) {
  auto shape = std::make_unique<btSphereShape>(radius);
  btTransform local(btQuaternion::getIdentity(), vec(offset));
  tool_shape_->addChildShape(local, shape.get());
  shapes_.push_back(std::move(shape));
}

void World::add_tool_capsule(std::array<double, 3> offset, double radius, double length) {
  auto shape = std::make_unique<btCapsuleShapeZ>(radius, length);
  btTransform local(btQuaternion::getIdentity(), vec(offset));
  tool_shape_->addChildShape(local, shape.get());
  shapes_.push_back(std::move(shape));
}

void World::create_tool(double mass, std::array<double, 3> inertia, std::array<double, 3> position,
                        std::array<double, 4> orientation, double friction) {
  if (tool_) {
    world_->removeRigidBody(tool_.get());
    tool_.reset();
  }
  btRigidBody::btRigidBodyConstructionInfo ci(mass, nullptr, tool_shape_.get(), vec(inertia));
  ci.m_startWorldTransform = btTransform(quat(orientation), vec(position));
  ci.m_friction = friction;
  ci.m_restitution = 0.0;
  ci.m_linearDamping = 0.0;
  ci.m_angularDamping = 0.0;
  tool_ = std::make_unique<btRigidBody>(ci);
  tool_->setActivationState(DISABLE_DEACTIVATION);
  // The environment carries the contact stiffness; the tool is rigid (1/k_tool ~ 0) and adds no
  // damping (Bullet sums both bodies' damping and combines stiffness in series).
  tool_->setContactStiffnessAndDamping(BT_LARGE_FLOAT, 0.0);
  world_->addRigidBody(tool_.get());
}

void World::apply_tool_wrench(std::array<double, 3> force, std::array<double, 3> torque) {
  if (!tool_) return;
  tool_->applyCentralForce(vec(force));
  tool_->applyTorque(vec(torque));
}

void World::step(double dt) {
  // maxSubSteps = 0: exactly one internal step of dt, no interpolation.
  world_->stepSimulation(dt, 0, dt);
  world_->clearForces();
}

BodyState World::tool_state() const {
  BodyState s{};
  if (!tool_) return s;
  const btTransform& t = tool_->getCenterOfMassTransform();
  btQuaternion q = t.getRotation();
  s.position = arr(t.getOrigin());
  s.orientation = {q.x(), q.y(), q.z(), q.w()};
  s.linear_velocity = arr(tool_->getLinearVelocity());
  s.angular_velocity = arr(tool_->getAngularVelocity());
  return s;
}

ContactReadout World::contact(double dt) const {
  ContactReadout r{};
  if (!tool_ || dt <= 0.0) return r;
  btVector3 force(0, 0, 0);
  btVector3 torque(0, 0, 0);
  const btVector3 com = tool_->getCenterOfMassPosition();
  const int n = dispatcher_->getNumManifolds();
  for (int i = 0; i < n; ++i) {
    const btPersistentManifold* m = dispatcher_->getManifoldByIndexInternal(i);
    const bool tool_is_a = m->getBody0() == tool_.get();
    const bool tool_is_b = m->getBody1() == tool_.get();
    if (!tool_is_a && !tool_is_b) continue;
    // normalWorldOnB points from B to A: the impulse on A is +normal, on B -normal.
    const double sign = tool_is_a ? 1.0 : -1.0;
    for (int j = 0; j < m->getNumContacts(); ++j) {
      const btManifoldPoint& p = m->getContactPoint(j);
      const btVector3 impulse = p.m_normalWorldOnB * p.getAppliedImpulse() +
                                p.m_lateralFrictionDir1 * p.m_appliedImpulseLateral1 +
                                p.m_lateralFrictionDir2 * p.m_appliedImpulseLateral2;
      const btVector3 f = impulse * (sign / dt);
      const btVector3 at = tool_is_a ? p.getPositionWorldOnA() : p.getPositionWorldOnB();
      force += f;
      torque += (at - com).cross(f);
      if (p.getAppliedImpulse() > 0.0) {
        r.points += 1;
        if (-p.getDistance() > r.max_penetration) r.max_penetration = -p.getDistance();
      }
    }
  }
  r.force = arr(force);
  r.torque = arr(torque);
  return r;
}

std::unique_ptr<World> new_world(std::array<double, 3> gravity) {
  return std::make_unique<World>(gravity);
}

}  // namespace comanip_sim
