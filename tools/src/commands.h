// The facecast subcommands. Each takes argv with argv[0] = the subcommand name and returns
// the process exit code (0 success, 1 failure, 2 usage error).
#pragma once

namespace facecast::tools {
int RunDemo(int argc, char** argv);
int RunSynth(int argc, char** argv);
int RunEncode(int argc, char** argv);
int RunDecode(int argc, char** argv);
int RunInspect(int argc, char** argv);
int RunConformance(int argc, char** argv);
int RunBench(int argc, char** argv);
int RunBenchRd(int argc,
               char** argv);  ///< `facecast bench rd ...`, cmd_bench_rd.cc + rd_sequences.h
// Reconstruction core (thesis ch. 3-4): tools/src/cmd_capture.cc, cmd_calibrate.cc,
// cmd_stereo.cc and cmd_bench_capture.cc (shared helpers in capture_tools.h).
int RunCapture(int argc, char** argv);
int RunCalibrate(int argc, char** argv);
int RunStereo(int argc, char** argv);
int RunBenchCapture(int argc, char** argv);  ///< `facecast bench rig|stereo ...`
// Spatio-temporal analysis (thesis ch. 5): one tools/src/cmd_*.cc per command (shared helpers
// in registration_tools.h, analysis_tools.h).
int RunEval(int argc, char** argv);
int RunBenchAnalysis(int argc, char** argv);  ///< `bench registration`, cmd_bench_registration.cc
// `facecast eval NAME` dispatches to these (cmd_eval.cc holds the table).
int RunEvalCapture(int argc, char** argv);       ///< cmd_eval_capture.cc
int RunEvalRegistration(int argc, char** argv);  ///< cmd_eval_registration.cc
int RunEvalFilter(int argc, char** argv);        ///< cmd_eval_filter.cc
int RunEvalAlignment(int argc, char** argv);     ///< cmd_eval_alignment.cc
int RunEvalPhonemes(int argc, char** argv);      ///< cmd_phonemes.cc
int RunEvalSpeech(int argc, char** argv);        ///< cmd_eval_speech.cc
int RunEvalChain(int argc, char** argv);         ///< cmd_eval_chain.cc
int RunBenchFilterAlign(int argc,
                        char** argv);      ///< `bench filter|alignment`, cmd_bench_filter_align.cc
int RunBenchSpeak(int argc, char** argv);  ///< `bench speak`, cmd_bench_speak.cc
int RunBenchMask(int argc, char** argv);   ///< `bench mask`, cmd_bench_mask.cc
// Archive-to-archive analysis (thesis ch. 5), tools/src/cmd_archive_analysis.cc.
int RunRegister(int argc, char** argv);
int RunTranscode(int argc, char** argv);
int RunFilter(int argc, char** argv);
int RunAlign(int argc, char** argv);
// Speech (thesis ch. 6): tools/src/cmd_phonemes.cc and tools/src/cmd_speak.cc.
int RunPhonemes(int argc, char** argv);
int RunSpeak(int argc, char** argv);
// Network builds only: the live-stream client (cmd_token.cc, cmd_publish.cc,
// cmd_subscribe.cc) and the server load test (cmd_loadtest.cc).
int RunToken(int argc, char** argv);
int RunPublish(int argc, char** argv);
int RunSubscribe(int argc, char** argv);
int RunLoadtest(int argc, char** argv);
}  // namespace facecast::tools
