// Helpers the spatio-temporal analysis commands (thesis ch. 5: eval filter|alignment, bench
// filter|alignment) share: the simulated stereo measurement noise and the rays of a map grid.
#pragma once

#include <random>
#include <vector>

#include <Eigen/Dense>

#include "facecast/model/maps.h"

namespace facecast::tools {

/// Spatially correlated, temporally independent measurement noise: white Gaussian noise
/// blurred with a Gaussian of `correlation_px`, rescaled to `rms_mm` over the measured pixels
/// (stereo noise is correlated over the NCC window, independent between frames).
void AddNoise(DisplacementMap* map, double rms_mm, double correlation_px, std::mt19937* rng);

/// The ray of every pixel of `g` (row-major) on the ellipsoid `e`.
std::vector<Eigen::Vector3d> Rays(const Ellipsoid& e, const MapGeometry& g);

}  // namespace facecast::tools
