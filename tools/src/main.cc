// facecast: the command-line program. Each subcommand is a thin layer over the libraries.
#include <cstring>
#include <iostream>
#include <string>

#include "commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* summary;
};

const Command kCommands[] = {
    {"demo", facecast::tools::RunDemo, "synthesise, encode, decode and mesh a talking head"},
    {"synth", facecast::tools::RunSynth, "write a procedural talking-head sequence"},
    {"encode", facecast::tools::RunEncode, "encode a sequence folder into an archive"},
    {"decode", facecast::tools::RunDecode, "reference decoder: archive to meshes"},
    {"inspect", facecast::tools::RunInspect, "stream header and per-track statistics"},
    {"transcode", facecast::tools::RunTranscode,
     "re-code an archive with other settings, with its rate and error"},
    {"conformance", facecast::tools::RunConformance, "check this decoder against test vectors"},
    {"capture", facecast::tools::RunCapture, "reconstruct EllipsoidFrames from rig images"},
    {"calibrate", facecast::tools::RunCalibrate, "chessboard calibration of a stereo pair"},
    {"stereo", facecast::tools::RunStereo, "NCC stereo matching of a rectified pair"},
    {"eval", facecast::tools::RunEval, "thesis evaluations (registration, filter, alignment)"},
    {"register", facecast::tools::RunRegister, "rigid registration of an archive (thesis 5.1)"},
    {"filter", facecast::tools::RunFilter, "adaptive spatio-temporal filtering (thesis 5.2)"},
    {"align", facecast::tools::RunAlign, "non-rigid alignment, dense flow fields (thesis 5.3)"},
    {"phonemes", facecast::tools::RunPhonemes, "timed phonemes and visemes of a WAV file"},
    {"speak", facecast::tools::RunSpeak, "visual speech synthesis from audio (thesis ch. 6)"},
    {"bench", facecast::tools::RunBench, "benchmarks (codec, rd, rig, stereo, registration, mask)"},
#ifdef FACECAST_HAVE_CLIENT
    {"token", facecast::tools::RunToken, "mint a room-scoped access token"},
    {"publish", facecast::tools::RunPublish, "publish a live stream to a server"},
    {"subscribe", facecast::tools::RunSubscribe, "receive a live stream from a server"},
    {"loadtest", facecast::tools::RunLoadtest, "fan-out server under load vs raw loopback TCP"},
#endif
};

void Usage(std::ostream& out) {
  out << "usage: facecast COMMAND [options]   (facecast COMMAND --help for details)\n\n"
         "facecast encodes 3D video of faces (ellipsoidal displacement maps + texture maps +\n"
         "ellipsoid/pose, after Ypsilos 2004) into a compressed stream and decodes it back\n"
         "into textured meshes.\n\ncommands:\n";
  for (const Command& c : kCommands) {
    std::string name = c.name;
    name.resize(13, ' ');
    out << "  " << name << c.summary << "\n";
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") ||
      !std::strcmp(argv[1], "help")) {
    Usage(argc < 2 ? std::cerr : std::cout);
    return argc < 2 ? 2 : 0;
  }
  if (!std::strcmp(argv[1], "--version")) {
    std::cout << "facecast 0.1.0 (stream format version 1)\n";
    return 0;
  }
  for (const Command& c : kCommands)
    if (!std::strcmp(argv[1], c.name)) return c.run(argc - 1, argv + 1);
  std::cerr << "facecast: unknown command '" << argv[1] << "'\n\n";
  Usage(std::cerr);
  return 2;
}
