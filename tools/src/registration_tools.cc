// Helpers shared by the registration commands (registration_tools.h).
#include "registration_tools.h"

#include <ctime>

namespace facecast::tools {

double CpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

Eigen::Vector3d RandomUnit(std::mt19937* rng) {
  std::normal_distribution<double> n;
  Eigen::Vector3d v;
  do v = Eigen::Vector3d(n(*rng), n(*rng), n(*rng));
  while (v.norm() < 1e-6);
  return v.normalized();
}

Eigen::Isometry3d RandomMotion(const Eigen::Vector3d& centre, double degrees, double mm,
                               std::mt19937* rng) {
  const Eigen::Vector3d axis = RandomUnit(rng), direction = RandomUnit(rng);
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = Eigen::AngleAxisd(degrees * kDeg, axis).toRotationMatrix();
  m.translation() = centre - m.linear() * centre + direction * mm;
  return m;
}

}  // namespace facecast::tools
