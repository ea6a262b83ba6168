// facecast eval NAME: the table of the thesis evaluations, each in its own cmd_eval_*.cc.
#include <cstdio>
#include <iostream>
#include <string>

#include "args.h"
#include "commands.h"

namespace facecast::tools {

int RunEval(int argc, char** argv) {
  struct Evaluation {
    const char* name;
    int (*run)(int, char**);
    const char* summary;
  };
  static const Evaluation kEvaluations[] = {
      {"capture", RunEvalCapture, "plane/sphere, ellipsoidal mapping, calibration (ch. 3-4)"},
      {"registration", RunEvalRegistration, "Monte-Carlo rigid registration (5.1)"},
      {"filter", RunEvalFilter, "adaptive spatio-temporal filtering (5.2, Table 5.2)"},
      {"alignment", RunEvalAlignment, "non-rigid alignment vs Farneback/DIS (5.3)"},
      {"phonemes", RunEvalPhonemes, "phoneme boundaries/viseme accuracy vs espeak-ng (6.1)"},
      {"speech", RunEvalSpeech, "synthesised vs captured speech frames (6.3, Fig. 6.6)"},
      {"chain", RunEvalChain, "capture -> low-rate coding -> decoder, vs ground truth"},
  };
  if (argc >= 2) {
    for (const Evaluation& e : kEvaluations)
      if (std::string(argv[1]) == e.name) return e.run(argc - 1, argv + 1);
  }
  std::string names;
  for (const Evaluation& e : kEvaluations) names += std::string(names.empty() ? "" : "|") + e.name;
  if (argc >= 2 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h")) {
    std::cout << "usage: facecast eval " << names << " [--json] [options]\n"
              << "Runs a thesis evaluation and prints its figures next to the thesis's.\n\n";
    for (const Evaluation& e : kEvaluations) std::printf("  %-14s%s\n", e.name, e.summary);
    return 0;
  }
  return Fail("eval", InvalidArgument("expected the evaluation name: " + names));
}

}  // namespace facecast::tools
