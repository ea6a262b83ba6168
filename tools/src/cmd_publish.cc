// facecast publish: a live stream to a facecast-server room at its native frame rate, from
// one of the client library's frame sources (live-encoded procedural head, archive, viseme
// mode).
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "args.h"
#include "commands.h"
#include "encoder_flags.h"
#include "facecast/capture/reconstruction/capture_session.h"
#include "facecast/capture/reconstruction/rig.h"
#include "facecast/capture/reconstruction/rig_scene.h"
#include "facecast/client/client.h"
#include "facecast/client/sources.h"
#include "facecast/client/viseme_mode.h"
#include "facecast/codec/options.h"
#include "net_flags.h"

namespace facecast::tools {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kPublishHelp[] =
    "usage: facecast publish --server HOST:PORT --room R --token T --source synth|capture\n"
    "                        [--seconds N] [encoder options]\n"
    "       facecast publish --server HOST:PORT --room R --token T --source FILE.mkv\n"
    "                        [--seconds N]\n"
    "       facecast publish --server HOST:PORT --room R --token T --source visemes\n"
    "                        --audio WAV --library LIB [--transcript TEXT] [--audio-kbps K]\n"
    "                        [--still-head] [--seconds N]\n"
    "\n"
    "Publishes a live stream at its native frame rate.\n"
    "  --source synth  the procedural head, encoded live (default 10 s)\n"
    "  --source capture  the simulated three-unit rig filming the procedural head (or --scene\n"
    "                  plane|sphere|FILE.ply), reconstructed live by a CaptureSession (--map N,\n"
    "                  default 128; --scale S of the 768x576 rig images, default 0.5;\n"
    "                  --register: registration in the loop) and encoded live (default 10 s).\n"
    "                  The simulation runs at what the CPU allows; when slower than the\n"
    "                  frame rate the stream falls behind real time (a note says so).\n"
    "  Live sources code with the low-rate profile by default: lossy x264, 300 kbit/s in\n"
    "  total (--bitrate RATE), preset veryfast, GOP 25; the encoder flags of `facecast\n"
    "  encode` apply (--lossless, --lossy, --bitrate, --max-error, --gop, --preset,\n"
    "  --displacement-codec, --texture-codec, --texture-psnr, --displacement-share, ...).\n"
    "  --source FILE   a facecast archive (whole file unless --seconds)\n"
    "  --source visemes  viseme mode: the library LIB (from facecast eval speech\n"
    "                  --save-library) once in the stream header, then per 40 ms frame the\n"
    "                  viseme events and head pose, with the audio of WAV as Opus (--audio-kbps,\n"
    "                  default 16); subscribers synthesise the face. The visemes come from\n"
    "                  PocketSphinx on WAV (forced alignment of --transcript TEXT, phone\n"
    "                  recognition without it). The pose is the procedural head's slow motion\n"
    "                  (standing in for a head tracker), or the identity with --still-head.\n"
    "  --seconds N     stop after N seconds of stream\n"
    "The server is HOST:PORT or tcp://, tls://, ws://, wss://HOST:PORT[/PATH] (TLS: --ca FILE\n"
    "trusts that PEM CA file instead of the system store; --insecure skips verification).\n"
    "Keyframe requests from subscribers make the live encoder (or the viseme packetiser) emit a\n"
    "keyframe.\n";

/// --source visemes: the performance from --audio, --library and --transcript, packetised.
/// Returns 0 with `source` set, or the exit code.
int OpenVisemeSource(const Args& args, std::unique_ptr<client::FrameSource>* source) {
  if (!args.Has("audio") || !args.Has("library"))
    return UsageError(args, "--source visemes needs --audio WAV and --library LIB");
  client::VisemeSourceOptions options;
  if (args.Has("audio-kbps")) {
    Result<double> kbps = args.GetDouble("audio-kbps", 6, 510);
    if (!kbps.ok()) return UsageError(args, "--audio-kbps must be a number in [6, 510]");
    options.audio.bitrate_bps = static_cast<int>(std::lround(*kbps * 1000));
  }
  std::vector<std::string> warnings;
  Result<client::VisemePerformance> performance =
      client::LoadVisemePerformance(args.Get("audio"), args.Get("library"), args.Get("transcript"),
                                    !args.Has("still-head"), &warnings);
  for (const std::string& w : warnings) NetNote(args, "warning: " + w);
  if (!performance.ok()) return NetFail(args, performance.status().message());
  Result<std::unique_ptr<client::VisemeStreamSource>> visemes =
      client::VisemeStreamSource::Create(std::move(*performance), options);
  if (!visemes.ok()) return NetFail(args, visemes.status().message());
  NetNote(args, "viseme mode: " + std::to_string((*visemes)->timeline().size()) + " visemes, " +
                    std::to_string((*visemes)->frame_count()) + " frames, library " +
                    std::to_string((*visemes)->header().visemes().library().size()) + " bytes");
  *source = client::MakeVisemeSource(std::move(*visemes));
  return 0;
}

/// --source capture: the simulated rig, reconstructed live. Returns -1 with `source` set
/// (or holding the error), or a usage error's exit code.
int OpenCaptureSource(const Args& args, const EncoderOptions& encoder,
                      Result<std::unique_ptr<client::FrameSource>>* source) {
  Result<int> map = args.Has("map") ? args.GetInt("map", 16, 1024) : Result<int>(128);
  if (!map.ok()) return UsageError(args, map.status().message());
  Result<double> scale = args.Has("scale") ? args.GetDouble("scale", 0.1, 2) : Result<double>(0.5);
  if (!scale.ok()) return UsageError(args, scale.status().message());
  struct LiveRig {
    std::unique_ptr<RigSimulator> rig;
    std::optional<CaptureSession> session;
    std::optional<RigScene> scene;
    bool register_frames = false;
  };
  auto live = std::make_shared<LiveRig>();
  CaptureSessionOptions options;
  options.reconstruction.map.width = options.reconstruction.map.height = *map;
  options.reconstruction.texture.width = options.reconstruction.texture.height = 2 * *map;
  options.reconstruction.stereo.guided_radius = 6;  // `capture`'s default
  options.register_frames = live->register_frames = args.Has("register");
  RigOptions rig_options;
  rig_options.scale = *scale;
  Result<std::unique_ptr<RigSimulator>> rig = RigSimulator::Create(rig_options);
  if (!rig.ok()) return *source = rig.status(), -1;
  live->rig = std::move(*rig);
  Result<CaptureSession> session = CaptureSession::CreateForRig(live->rig->units(), options);
  if (!session.ok()) return *source = session.status(), -1;
  live->session.emplace(std::move(*session));
  ProceduralHeadOptions head;
  head.map = options.reconstruction.map;
  Result<RigScene> scene = RigScene::Create(args.Has("scene") ? args.Get("scene") : "head", head);
  if (!scene.ok()) return *source = scene.status(), -1;
  live->scene.emplace(std::move(*scene));
  StreamParams params;
  params.map = options.reconstruction.map;
  params.range_mm = options.reconstruction.range_mm;
  params.texture_width = params.texture_height = 2 * *map;
  NetNote(args, "live capture: rig " + std::to_string(rig_options.ScaledWidth()) + "x" +
                    std::to_string(rig_options.ScaledHeight()) + ", map " + std::to_string(*map) +
                    "^2" + (live->register_frames ? ", registration in the loop" : ""));
  *source =
      client::MakeLiveSource(params, encoder, [live](uint32_t index) -> Result<EllipsoidFrame> {
        Result<TriangleMesh> mesh = live->scene->Frame(index);
        if (!mesh.ok()) return mesh.status();
        Result<RigFrame> images = live->rig->Render(*mesh);
        if (!images.ok()) return images.status();
        // As `capture`: the procedural head's known pose stands in for registration unless
        // --register (then only frame 0 starts from it).
        const bool procedural = live->scene->is_procedural_head();
        const Ellipsoid known = live->scene->head().FrameEllipsoid(index);
        const bool use_known = procedural && (!live->register_frames || index == 0);
        Result<EllipsoidFrame> frame =
            live->session->Process(*images, use_known ? &known : nullptr);
        if (!frame.ok()) return frame.status();
        if (procedural && !live->register_frames) frame->pose = live->scene->head().HeadPose(index);
        return frame;
      });
  return -1;
}

}  // namespace

int RunPublish(int argc, char** argv) {
  std::vector<FlagSpec> flags = {
      {"source", "SOURCE", "", ""}, {"seconds", "N", "", ""},       {"audio", "WAV", "", ""},
      {"library", "LIB", "", ""},   {"transcript", "TEXT", "", ""}, {"audio-kbps", "K", "", ""},
      {"still-head", "", "", ""},   {"scene", "SCENE", "", ""},     {"map", "N", "", ""},
      {"scale", "S", "", ""},       {"register", "", "", ""}};
  AppendEncoderFlags(&flags, LowRateProfile());
  Args args = ClientArgs("publish", kPublishHelp, std::move(flags));
  client::ClientOptions options;
  if (int rc = ParseClientArgs(&args, argc, argv, &options); rc >= 0) return rc;
  if (!args.Has("source")) return UsageError(args, "--source is required");
  const std::string source_name = args.Get("source");
  double seconds = -1;
  if (int rc = SecondsFromArgs(args, &seconds); rc >= 0) return rc;
  const bool viseme_mode = source_name == "visemes";
  for (const char* flag : {"audio", "library", "transcript", "audio-kbps", "still-head"})
    if (!viseme_mode && args.Has(flag))
      return UsageError(args, std::string("--") + flag + " is for --source visemes");
  const bool live_capture = source_name == "capture";
  for (const char* flag : {"scene", "map", "scale", "register"})
    if (!live_capture && args.Has(flag))
      return UsageError(args, std::string("--") + flag + " is for --source capture");
  const bool encodes = source_name == "synth" || live_capture;
  if (!encodes)
    for (const char* flag :
         {"lossless", "lossy", "bitrate", "max-error", "gop", "preset", "displacement-codec",
          "texture-codec", "texture-psnr", "displacement-share", "displacement-bits",
          "displacement-crf", "texture-crf", "threads", "max-edge"})
      if (args.Has(flag))
        return UsageError(args, std::string("--") + flag +
                                    " is for the live sources (synth, capture); an archive "
                                    "and viseme mode are sent as they are");
  EncoderOptions encoder = LowRateProfile();
  if (encodes) {
    Result<EncoderOptions> parsed = EncoderOptionsFromArgs(args, LowRateProfile());
    if (!parsed.ok()) return UsageError(args, parsed.status().message());
    encoder = *parsed;
  }

  std::unique_ptr<client::FrameSource> source;
  if (viseme_mode) {
    if (int rc = OpenVisemeSource(args, &source); rc != 0) return rc;
  } else {
    Result<std::unique_ptr<client::FrameSource>> opened = InvalidArgument("no source");
    if (source_name == "synth") {
      opened = client::MakeLiveHeadSource(encoder);
    } else if (live_capture) {
      if (int rc = OpenCaptureSource(args, encoder, &opened); rc >= 0) return rc;
    } else {
      opened = client::MakeArchiveSource(source_name);
    }
    if (!opened.ok()) return NetFail(args, opened.status().message());
    source = std::move(*opened);
    if (encodes && seconds < 0) seconds = 10;
  }
  const double fps = source->frame_rate();

  Result<std::unique_ptr<client::Publisher>> connected = client::Publisher::Connect(options);
  if (!connected.ok()) return NetFail(args, connected.status().message());
  client::Publisher& publisher = **connected;
  if (Status s = publisher.SendHeader(source->header()); !s.ok()) return NetFail(args, s.message());

  const Clock::time_point start = Clock::now();
  const int64_t max_frames = seconds < 0 ? std::numeric_limits<int64_t>::max()
                                         : static_cast<int64_t>(std::llround(seconds * fps));
  int64_t sent = 0;
  int64_t last_pts = -1;
  bool warned_keyframe = false;
  Status failure;
  // Sends a tick's frames; false after a permanent refusal (it goes into `failure`).
  auto send = [&](std::vector<proto::FramePacket>& packets) -> bool {
    for (proto::FramePacket& packet : packets) {
      packet.mutable_header()->set_timestamp_us(UnixMicros());  // for receive latency
      Status s = publisher.SendFramePacket(packet);
      ++sent;
      if (s.ok()) last_pts = packet.header().pts();
      if (!s.ok() && !publisher.server_error().message.empty() &&
          client::IsPermanent(publisher.server_error().code)) {
        failure = s;
        return false;
      }
      if (!s.ok()) NetNote(args, "frame " + std::to_string(sent - 1) + " not sent: " + s.message());
    }
    return true;
  };
  std::vector<proto::FramePacket> packets;
  for (int64_t i = 0; i < max_frames && failure.ok(); ++i) {
    // Native frame rate: frame i leaves at start + i / fps.
    std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>(
                                              1e6 * static_cast<double>(i) / fps)));
    const bool keyframe_wanted = publisher.TakeKeyframeRequest();
    if (keyframe_wanted && !source->makes_keyframes() && !warned_keyframe) {
      NetNote(args, "keyframe requested; an archive keeps its GOPs");
      warned_keyframe = true;
    }
    packets.clear();
    Status s = source->Next(keyframe_wanted, &packets);
    if (s.code() == StatusCode::kEndOfStream) break;
    if (!s.ok()) return NetFail(args, s.message());
    send(packets);
  }
  if (failure.ok()) {
    packets.clear();
    if (source->Flush(&packets).ok()) send(packets);
  }
  if (failure.ok()) {
    if (Status s = publisher.SendEndOfStream(source->end_reason(), last_pts); !s.ok())
      NetNote(args, "end of stream not sent: " + s.message());
  }
  if (const std::string note = source->QualityNote(); !note.empty()) NetNote(args, note);
  const client::PublisherStats& st = publisher.stats();
  std::fprintf(stderr,
               "facecast publish: frames_sent=%llu bytes_sent=%llu dropped=%llu "
               "keyframe_requests=%llu reconnects=%llu\n",
               static_cast<unsigned long long>(st.frames_sent),
               static_cast<unsigned long long>(st.bytes_sent),
               static_cast<unsigned long long>(st.frames_dropped),
               static_cast<unsigned long long>(st.keyframe_requests),
               static_cast<unsigned long long>(st.reconnects));
  if (!failure.ok()) return NetFail(args, failure.message());
  return 0;
}

}  // namespace facecast::tools
