// Helpers the reconstruction commands (thesis ch. 3-4: capture, calibrate, stereo, bench
// rig|stereo, eval capture) share: grey images, scene meshes by name, the stereo flags and
// the simulated rig with its exact-calibration reconstructor.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "args.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/reconstruction/mesh_types.h"
#include "facecast/capture/reconstruction/reconstruction.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/stereo.h"
#include "facecast/model/status.h"

namespace facecast::tools {

/// A PNG as 8-bit grey (ITU-R 601 luma).
Result<GrayImage> ReadGray(const std::string& path);
Status WriteGray(const std::string& path, const GrayImage& gray);

/// Creates `dir` and its missing parents (std::filesystem, no shell); kIoError names the
/// folder and the system's reason.
Status MakeDirectories(const std::string& dir);

/// Scene meshes by name: head (procedural, frame k), plane, sphere, or a PLY path (centred,
/// painted when it has no colours, swaying rigidly by at most 5 deg).
Result<TriangleMesh> SceneMesh(const std::string& source, const ProceduralHead& head,
                               uint32_t frame);

/// --refine, --refine-window, --outlier and --plane-radius into `o` (the sub-pixel refinement
/// and outlier filter beyond the thesis).
Status RefinementFromArgs(const Args& args, StereoOptions* o);
void AppendRefinementFlags(std::vector<FlagSpec>* flags);
/// The stereo flags (AppendStereoFlags) into StereoOptions; a bad flag sets `*status`.
/// `face_steps`: whether the face-capture steps (silhouette filter, largest component) are on
/// when --silhouette / --largest-component are not given (on for the rig, off for photographs).
StereoOptions StereoFromArgs(const Args& args, Status* status, bool face_steps = true);
void AppendStereoFlags(std::vector<FlagSpec>* flags, bool face_steps = true);
/// One line saying which bound on t1 applied (empty when none): the log of a stereo run.
std::string ThresholdBoundNote(const StereoStats& stats, const StereoOptions& options);

/// The simulated rig and a reconstructor with its exact calibration.
struct Scene {
  std::unique_ptr<RigSimulator> rig;
  std::unique_ptr<Reconstructor> reconstructor;
};
Result<Scene> MakeScene(const RigOptions& rig_options, const ReconstructionOptions& rec_options);

}  // namespace facecast::tools
