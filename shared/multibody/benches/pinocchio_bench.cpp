// Pinocchio side of the multibody benchmark (scripts/bench-multibody.sh builds and runs it
// against the `pin` wheel's own headers and libraries). Same robots, same operations and the same
// kind of random states as benches/dynamics.rs; prints one "name ns/call" line per case.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

namespace pin = pinocchio;
using Clock = std::chrono::steady_clock;

template <class F>
double ns_per_call(F&& f, int n) {
  for (int i = 0; i < n / 10; ++i) f(i);  // warm-up
  double best = 1e300;
  for (int rep = 0; rep < 5; ++rep) {  // best of 5, like criterion's lower estimate
    auto t0 = Clock::now();
    for (int i = 0; i < n; ++i) f(i);
    double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / n;
    if (ns < best) best = ns;
  }
  return best;
}

void bench(const std::string& label, const std::string& urdf, bool floating, const std::string& frame) {
  pin::Model model;
  if (floating)
    pin::urdf::buildModel(urdf, pin::JointModelFreeFlyer(), model);
  else
    pin::urdf::buildModel(urdf, model);
  model.gravity.setZero();
  pin::Data data(model);
  const int K = 64;
  std::vector<Eigen::VectorXd> q(K), v(K), tau(K), a(K);
  for (int k = 0; k < K; ++k) {
    q[k] = pin::randomConfiguration(model, -Eigen::VectorXd::Ones(model.nq), Eigen::VectorXd::Ones(model.nq));
    v[k] = Eigen::VectorXd::Random(model.nv) * 0.5;
    tau[k] = Eigen::VectorXd::Random(model.nv) * 5.0;
    a[k] = Eigen::VectorXd::Random(model.nv);
  }
  const auto fid = model.getFrameId(frame);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J(6, model.nv);
  double sink = 0;
  const int N = 200000;
  std::printf("%s aba %.1f\n", label.c_str(), ns_per_call([&](int i) { sink += pin::aba(model, data, q[i % K], v[i % K], tau[i % K])[0]; }, N));
  std::printf("%s rnea %.1f\n", label.c_str(), ns_per_call([&](int i) { sink += pin::rnea(model, data, q[i % K], v[i % K], a[i % K])[0]; }, N));
  std::printf("%s crba %.1f\n", label.c_str(), ns_per_call([&](int i) { sink += pin::crba(model, data, q[i % K])(0, 0); }, N));
  std::printf("%s jacobian+jdot_u %.1f\n", label.c_str(), ns_per_call([&](int i) {
    // frame Jacobian and classical bias acceleration of the frame origin, world-aligned
    pin::forwardKinematics(model, data, q[i % K], v[i % K], Eigen::VectorXd::Zero(model.nv));
    pin::computeJointJacobians(model, data);
    pin::updateFramePlacement(model, data, fid);
    J.setZero();
    pin::getFrameJacobian(model, data, fid, pin::LOCAL_WORLD_ALIGNED, J);
    sink += J(0, 0) + pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED).linear()[0];
  }, N / 4));
  if (sink == 12345.678) std::printf("(sink)\n");
}

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s CHASER_URDF PANDA_URDF\n", argv[0]);
    return 2;
  }
  bench("chaser-floating", argv[1], true, "tool0");
  bench("panda-fixed", argv[2], false, "panda_hand_tcp");
  return 0;
}
