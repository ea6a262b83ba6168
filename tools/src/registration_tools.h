// Helpers the registration commands (thesis §5.1: eval registration, bench registration)
// share: thread CPU time and random rigid motions of the head.
#pragma once

#include <random>

#include <Eigen/Geometry>

namespace facecast::tools {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDeg = kPi / 180;

/// CPU seconds of the calling thread.
double CpuSeconds();

/// A random unit vector (uniform on the sphere).
Eigen::Vector3d RandomUnit(std::mt19937* rng);

// The motion M of the head: rotation by `degrees` about a random axis through the head centre
// followed by a translation of `mm` in a random direction.
Eigen::Isometry3d RandomMotion(const Eigen::Vector3d& centre, double degrees, double mm,
                               std::mt19937* rng);

}  // namespace facecast::tools
