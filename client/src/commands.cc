#include "facecast/client/commands.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "facecast/capture/procedural_head.h"
#include "facecast/client/client.h"
#include "facecast/client/viseme_mode.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/encoder.h"
#include "facecast/codec/framing.h"
#include "facecast/codec/mesh.h"
#include "facecast/codec/options.h"
#include "facecast/net/auth.h"

namespace facecast::client {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kTokenUsage[] =
    "usage: facecast token --room R --role publish|subscribe --ttl SECONDS [--secret S]\n"
    "\n"
    "Prints a room-scoped token valid for SECONDS (HMAC-SHA256 with the server's secret).\n"
    "  --room R        room name, [A-Za-z0-9._-], at most 128 characters\n"
    "  --role ROLE     publish or subscribe\n"
    "  --ttl SECONDS   lifetime, 1 .. 315360000\n"
    "  --secret S      the server's secret (default: $FACECAST_SECRET), at least 16 bytes\n";

constexpr char kPublishUsage[] =
    "usage: facecast publish --server HOST:PORT --room R --token T --source synth|FILE.mkv\n"
    "                        [--seconds N]\n"
    "       facecast publish --server HOST:PORT --room R --token T --source visemes\n"
    "                        --audio WAV --library LIB [--transcript TEXT] [--audio-kbps K]\n"
    "                        [--still-head] [--seconds N]\n"
    "\n"
    "Publishes a live stream at its native frame rate.\n"
    "  --source synth  the procedural head, encoded live (default 10 s)\n"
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

constexpr char kSubscribeUsage[] =
    "usage: facecast subscribe --server HOST:PORT --room R --token T [--seconds N]\n"
    "                          [--out DIR | --archive FILE.mkv | --stats]\n"
    "\n"
    "Receives a live stream (reconnecting with backoff when the connection drops).\n"
    "  --out DIR         decode every frame into DIR/frame_NNNNNN.ply (textured mesh)\n"
    "  --archive FILE    re-mux the coded frames into a Matroska archive\n"
    "  --stats           print one key=value line per second: fps, kbit/s, latency (default)\n"
    "  --seconds N       stop after N seconds (default: until the stream ends or fails)\n"
    "  --until-end       with --seconds: also stop when the publisher ends its stream\n"
    "Without --seconds it exits 0 when the publisher ends its stream (EndOfStream) or\n"
    "disconnects; with --seconds it keeps waiting for the room's next stream.\n"
    "A viseme-mode stream (publish --source visemes) is synthesised from its viseme library:\n"
    "--out writes the synthesised meshes, --archive encodes the synthesised frames losslessly\n"
    "with the audio track into a normal archive, and at the end a line gives the stream's\n"
    "steady-state rate (frame messages after the header, kbit/s).\n"
    "The server is HOST:PORT or tcp://, tls://, ws://, wss://HOST:PORT[/PATH] (TLS: --ca FILE\n"
    "trusts that PEM CA file instead of the system store; --insecure skips verification).\n";

struct Args {
  std::map<std::string, std::string> values;
  std::set<std::string> flags;
  bool help = false;
  bool Has(const std::string& k) const { return values.count(k) > 0 || flags.count(k) > 0; }
  std::string Get(const std::string& k) const {
    auto it = values.find(k);
    return it == values.end() ? std::string() : it->second;
  }
};

Status ParseArgs(int argc, char** argv, const std::set<std::string>& with_value,
                 const std::set<std::string>& booleans, Args* args) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      args->help = true;
    } else if (with_value.count(arg)) {
      if (i + 1 >= argc) return InvalidArgument(arg + " needs a value");
      args->values[arg] = argv[++i];
    } else if (booleans.count(arg)) {
      args->flags.insert(arg);
    } else {
      return InvalidArgument("unknown argument '" + arg + "'");
    }
  }
  return Status::Ok();
}

int Usage(const char* command, const char* usage, const std::string& message) {
  std::fprintf(stderr, "facecast %s: %s\n\n%s", command, message.c_str(), usage);
  return 2;
}

int Fail(const char* command, const std::string& message) {
  std::fprintf(stderr, "facecast %s: %s\n", command, message.c_str());
  return 1;
}

bool ParseNumber(const std::string& text, double lo, double hi, double* out) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || !(v >= lo && v <= hi)) return false;
  *out = v;
  return true;
}

int64_t UnixMicros() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

/// Common --server/--room/--token handling of publish and subscribe.
int ClientOptionsFromArgs(const char* command, const char* usage, const Args& args,
                          ClientOptions* options) {
  for (const char* required : {"--server", "--room", "--token"})
    if (!args.Has(required)) return Usage(command, usage, std::string(required) + " is required");
  options->server = args.Get("--server");
  options->room = args.Get("--room");
  options->token = args.Get("--token");
  options->tls_ca_file = args.Get("--ca");
  options->tls_insecure = args.Has("--insecure");
  options->client_name = std::string("facecast ") + command;
  if (Status s = net::ValidateRoomName(options->room); !s.ok())
    return Usage(command, usage, s.message());
  if (Status s = options->Validate(); !s.ok()) return Usage(command, usage, s.message());
  return 0;
}

}  // namespace

int RunTokenCommand(int argc, char** argv) {
  Args args;
  if (Status s = ParseArgs(argc, argv, {"--room", "--role", "--ttl", "--secret"}, {}, &args);
      !s.ok())
    return Usage("token", kTokenUsage, s.message());
  if (args.help) {
    std::fputs(kTokenUsage, stdout);
    return 0;
  }
  for (const char* required : {"--room", "--role", "--ttl"})
    if (!args.Has(required))
      return Usage("token", kTokenUsage, std::string(required) + " is required");
  Result<proto::Role> role = net::ParseRole(args.Get("--role"));
  if (!role.ok()) return Usage("token", kTokenUsage, role.status().message());
  double ttl = 0;
  if (!ParseNumber(args.Get("--ttl"), 1, 315360000, &ttl) || ttl != std::floor(ttl))
    return Usage("token", kTokenUsage, "--ttl must be a whole number of seconds in [1, 315360000]");
  std::string secret = args.Get("--secret");
  if (secret.empty()) {
    const char* env = std::getenv("FACECAST_SECRET");
    if (env) secret = env;
  }
  if (secret.empty())
    return Usage("token", kTokenUsage, "no secret: give --secret or set FACECAST_SECRET");
  net::TokenClaims claims;
  claims.room = args.Get("--room");
  claims.role = *role;
  claims.expiry_unix = net::UnixNow() + static_cast<int64_t>(ttl);
  Result<std::string> token = net::MintToken(claims, secret);
  if (!token.ok()) return Usage("token", kTokenUsage, token.status().message());
  std::printf("%s\n", token->c_str());
  return 0;
}

int RunPublishCommand(int argc, char** argv) {
  Args args;
  if (Status s = ParseArgs(argc, argv,
                           {"--server", "--room", "--token", "--source", "--seconds", "--ca",
                            "--audio", "--library", "--transcript", "--audio-kbps"},
                           {"--insecure", "--still-head"}, &args);
      !s.ok())
    return Usage("publish", kPublishUsage, s.message());
  if (args.help) {
    std::fputs(kPublishUsage, stdout);
    return 0;
  }
  ClientOptions options;
  if (int rc = ClientOptionsFromArgs("publish", kPublishUsage, args, &options); rc != 0) return rc;
  if (!args.Has("--source")) return Usage("publish", kPublishUsage, "--source is required");
  const std::string source = args.Get("--source");
  double seconds = -1;
  if (args.Has("--seconds") && !ParseNumber(args.Get("--seconds"), 0, 1e7, &seconds))
    return Usage("publish", kPublishUsage, "--seconds must be a number >= 0");
  const bool viseme_mode = source == "visemes";
  for (const char* flag : {"--audio", "--library", "--transcript", "--audio-kbps", "--still-head"})
    if (!viseme_mode && args.Has(flag))
      return Usage("publish", kPublishUsage, std::string(flag) + " is for --source visemes");

  // The source: the live procedural head through the encoder, an archive, or viseme mode.
  std::unique_ptr<ProceduralHead> head;
  std::unique_ptr<FrameEncoder> encoder;
  std::unique_ptr<ArchiveReader> reader;
  std::unique_ptr<VisemeStreamSource> visemes;
  proto::StreamHeader header;
  if (viseme_mode) {
    if (!args.Has("--audio") || !args.Has("--library"))
      return Usage("publish", kPublishUsage,
                   "--source visemes needs --audio WAV and --library LIB");
    VisemeSourceOptions viseme_options;
    if (args.Has("--audio-kbps")) {
      double kbps = 0;
      if (!ParseNumber(args.Get("--audio-kbps"), 6, 510, &kbps))
        return Usage("publish", kPublishUsage, "--audio-kbps must be a number in [6, 510]");
      viseme_options.audio.bitrate_bps = static_cast<int>(std::lround(kbps * 1000));
    }
    std::vector<std::string> warnings;
    Result<VisemePerformance> performance =
        LoadVisemePerformance(args.Get("--audio"), args.Get("--library"), args.Get("--transcript"),
                              !args.Has("--still-head"), &warnings);
    for (const std::string& w : warnings)
      std::fprintf(stderr, "facecast publish: warning: %s\n", w.c_str());
    if (!performance.ok()) return Fail("publish", performance.status().message());
    Result<std::unique_ptr<VisemeStreamSource>> v =
        VisemeStreamSource::Create(std::move(*performance), viseme_options);
    if (!v.ok()) return Fail("publish", v.status().message());
    visemes = std::move(*v);
    header = visemes->header();
    std::fprintf(
        stderr, "facecast publish: viseme mode: %zu visemes, %d frames, library %zu bytes\n",
        visemes->timeline().size(), visemes->frame_count(), header.visemes().library().size());
  } else if (source == "synth") {
    ProceduralHeadOptions head_options;
    if (Status s = head_options.Validate(); !s.ok()) return Fail("publish", s.message());
    head = std::make_unique<ProceduralHead>(head_options);
    StreamParams params;
    params.map = head_options.map;
    params.range_mm = head_options.range_mm;
    params.texture_width = head_options.texture_width;
    params.texture_height = head_options.texture_height;
    params.frame_rate_num = static_cast<int>(std::lround(head_options.frame_rate));
    params.frame_rate_den = 1;
    Result<std::unique_ptr<FrameEncoder>> e = FrameEncoder::Create(params, EncoderOptions());
    if (!e.ok()) return Fail("publish", e.status().message());
    encoder = std::move(*e);
    header = encoder->header();
    if (seconds < 0) seconds = 10;
  } else {
    Result<std::unique_ptr<ArchiveReader>> r = ArchiveReader::Open(source);
    if (!r.ok()) return Fail("publish", r.status().message());
    reader = std::move(*r);
    header = reader->header();
  }
  double fps = 25.0;
  if (header.frame_rate().num() > 0 && header.frame_rate().den() > 0)
    fps = static_cast<double>(header.frame_rate().num()) / header.frame_rate().den();

  Result<std::unique_ptr<Publisher>> connected = Publisher::Connect(options);
  if (!connected.ok()) return Fail("publish", connected.status().message());
  Publisher& publisher = **connected;
  if (Status s = publisher.SendHeader(header); !s.ok()) return Fail("publish", s.message());

  const Clock::time_point start = Clock::now();
  const int64_t max_frames = seconds < 0 ? std::numeric_limits<int64_t>::max()
                                         : static_cast<int64_t>(std::llround(seconds * fps));
  int64_t sent = 0;
  int64_t last_pts = -1;
  bool warned_file_keyframe = false;
  Status failure;
  auto send = [&](EncodedFrame& frame) -> bool {
    frame.header.set_timestamp_us(UnixMicros());  // live capture time, for receive latency
    Status s = publisher.SendFrame(frame);
    ++sent;
    if (s.ok()) last_pts = frame.header.pts();
    if (!s.ok() && !publisher.server_error().message.empty() &&
        IsPermanent(publisher.server_error().code)) {
      failure = s;
      return false;
    }
    if (!s.ok())
      std::fprintf(stderr, "facecast publish: frame %lld not sent: %s\n",
                   static_cast<long long>(sent - 1), s.message().c_str());
    return true;
  };
  for (int64_t i = 0; i < max_frames && failure.ok(); ++i) {
    // Native frame rate: frame i leaves at start + i / fps.
    std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>(
                                              1e6 * static_cast<double>(i) / fps)));
    const bool keyframe_wanted = publisher.TakeKeyframeRequest();
    if (visemes) {
      Result<proto::FramePacket> packet = visemes->Next(keyframe_wanted);
      if (!packet.ok() && packet.status().code() == StatusCode::kEndOfStream) break;
      if (!packet.ok()) return Fail("publish", packet.status().message());
      packet->mutable_header()->set_timestamp_us(UnixMicros());
      Status s = publisher.SendFramePacket(*packet);
      ++sent;
      if (s.ok()) last_pts = packet->header().pts();
      if (!s.ok() && !publisher.server_error().message.empty() &&
          IsPermanent(publisher.server_error().code)) {
        failure = s;
        break;
      }
      if (!s.ok())
        std::fprintf(stderr, "facecast publish: frame %lld not sent: %s\n",
                     static_cast<long long>(sent - 1), s.message().c_str());
    } else if (encoder) {
      if (keyframe_wanted) encoder->RequestKeyframe();
      EllipsoidFrame frame = head->Frame(static_cast<uint32_t>(i));
      if (Status s = encoder->SendFrame(&frame); !s.ok()) return Fail("publish", s.message());
      EncodedFrame coded;
      while (encoder->ReceiveFrame(&coded).ok())
        if (!send(coded)) break;
    } else {
      if (keyframe_wanted && !warned_file_keyframe) {
        std::fprintf(stderr, "facecast publish: keyframe requested; an archive keeps its GOPs\n");
        warned_file_keyframe = true;
      }
      EncodedFrame coded;
      Status s = reader->Read(&coded);
      if (s.code() == StatusCode::kEndOfStream) break;
      if (!s.ok()) return Fail("publish", s.message());
      if (!send(coded)) break;
    }
  }
  if (encoder && failure.ok()) {
    if (encoder->SendFrame(nullptr).ok()) {
      EncodedFrame coded;
      while (encoder->ReceiveFrame(&coded).ok())
        if (!send(coded)) break;
    }
  }
  if (failure.ok()) {
    const char* reason = encoder || visemes ? "source finished" : "end of archive";
    if (Status s = publisher.SendEndOfStream(reason, last_pts); !s.ok())
      std::fprintf(stderr, "facecast publish: end of stream not sent: %s\n", s.message().c_str());
  }
  const PublisherStats& st = publisher.stats();
  std::fprintf(stderr,
               "facecast publish: frames_sent=%llu bytes_sent=%llu dropped=%llu "
               "keyframe_requests=%llu reconnects=%llu\n",
               static_cast<unsigned long long>(st.frames_sent),
               static_cast<unsigned long long>(st.bytes_sent),
               static_cast<unsigned long long>(st.frames_dropped),
               static_cast<unsigned long long>(st.keyframe_requests),
               static_cast<unsigned long long>(st.reconnects));
  if (!failure.ok()) return Fail("publish", failure.message());
  return 0;
}

int RunSubscribeCommand(int argc, char** argv) {
  Args args;
  if (Status s = ParseArgs(
          argc, argv, {"--server", "--room", "--token", "--seconds", "--out", "--archive", "--ca"},
          {"--stats", "--until-end", "--insecure"}, &args);
      !s.ok())
    return Usage("subscribe", kSubscribeUsage, s.message());
  if (args.help) {
    std::fputs(kSubscribeUsage, stdout);
    return 0;
  }
  ClientOptions options;
  if (int rc = ClientOptionsFromArgs("subscribe", kSubscribeUsage, args, &options); rc != 0)
    return rc;
  const int modes = args.Has("--out") + args.Has("--archive") + args.Has("--stats");
  if (modes > 1)
    return Usage("subscribe", kSubscribeUsage, "give one of --out, --archive, --stats");
  double seconds = -1;
  if (args.Has("--seconds") && !ParseNumber(args.Get("--seconds"), 0, 1e7, &seconds))
    return Usage("subscribe", kSubscribeUsage, "--seconds must be a number >= 0");
  const std::string out_dir = args.Get("--out");
  const std::string archive_path = args.Get("--archive");
  if (!out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) return Fail("subscribe", "cannot create " + out_dir + ": " + ec.message());
  }

  Status failure;
  std::unique_ptr<FrameDecoder> decoder;
  std::unique_ptr<ArchiveWriter> writer;
  StreamParams params;
  TriangulationOptions triangulation;
  proto::StreamHeader current_header;
  uint64_t meshes = 0;
  // Viseme mode: the receiver of the current stream, and with --archive the lossless encoder
  // of the synthesised frames (audio held by encoder pts until its coded frame comes out).
  const bool stats_only = out_dir.empty() && archive_path.empty();
  std::unique_ptr<VisemeReceiver> visemes;
  std::unique_ptr<FrameEncoder> viseme_encoder;
  std::map<int64_t, std::pair<int64_t, std::vector<AudioPacket>>> viseme_audio;
  int64_t viseme_encoder_pts = 0;
  double viseme_samples_per_frame = 0;
  // The frame messages of the current viseme stream: count and bytes on the wire (length
  // prefix + Envelope, as the server relays them).
  uint64_t viseme_frame_bytes = 0, viseme_frames = 0;
  size_t viseme_library_bytes = 0;
  // Writes the mesh of a decoded or synthesised frame; false when writing failed.
  auto write_mesh = [&](const EllipsoidFrame& frame) -> bool {
    Result<Mesh> mesh =
        TriangulateFrame(frame, params.map, DisplacementQuantiser(params.range_mm), triangulation);
    if (!mesh.ok()) {
      std::fprintf(stderr, "facecast subscribe: %s\n", mesh.status().message().c_str());
      return true;
    }
    char name[64];
    std::snprintf(name, sizeof(name), "frame_%06u.ply", frame.index);
    if (Status w = WritePly((std::filesystem::path(out_dir) / name).string(), *mesh); !w.ok()) {
      failure = w;
      return false;
    }
    ++meshes;
    return true;
  };
  // Viseme --archive: drains the encoder into the archive, each frame with its audio.
  auto drain_viseme_encoder = [&]() -> Status {
    EncodedFrame coded;
    while (viseme_encoder->ReceiveFrame(&coded).ok()) {
      auto audio = viseme_audio.find(coded.header.pts());
      if (audio != viseme_audio.end()) {
        if (!audio->second.second.empty()) coded.header.set_audio_pts(audio->second.first);
        coded.audio = std::move(audio->second.second);
        viseme_audio.erase(audio);
      }
      FACECAST_RETURN_IF_ERROR(writer->Write(coded));
    }
    return Status::Ok();
  };
  // Per-second statistics.
  Clock::time_point window_start = Clock::now();
  uint64_t window_frames = 0, window_bytes_base = 0;
  double window_latency_sum = 0, window_latency_max = 0;
  uint64_t window_latency_n = 0;
  const Clock::time_point run_start = Clock::now();

  std::unique_ptr<Subscriber> subscriber;
  SubscriberCallbacks callbacks;
  callbacks.on_header = [&](const proto::StreamHeader& header) {
    if (IsVisemeModeHeader(header)) {
      if (writer && header.SerializeAsString() != current_header.SerializeAsString()) {
        failure = Unsupported("the stream header changed; an archive holds one stream");
        subscriber->Stop();
        return;
      }
      Result<std::unique_ptr<VisemeReceiver>> r = VisemeReceiver::Create(header);
      if (!r.ok()) {
        failure = r.status().WithContext("stream header");
        subscriber->Stop();
        return;
      }
      visemes = std::move(*r);
      decoder.reset();
      const VisemeLibrary& library = visemes->library();
      params.map = library.map;
      params.range_mm = library.range_mm;
      params.texture_width = library.texture_width;
      params.texture_height = library.texture_height;
      params.frame_rate_num = header.frame_rate().num();
      params.frame_rate_den = header.frame_rate().den();
      triangulation.max_edge_mm = header.mesh().max_edge_mm();
      viseme_samples_per_frame = kAudioSampleRateHz / visemes->frame_rate();
      if (!archive_path.empty() && !writer) {
        // The synthesised frames, coded losslessly, with the stream's audio track.
        EncoderOptions encoder_options;
        encoder_options.gop_size = static_cast<int>(header.gop_size());
        encoder_options.mesh_max_edge_mm = header.mesh().max_edge_mm();
        Result<std::unique_ptr<FrameEncoder>> e = FrameEncoder::Create(params, encoder_options);
        if (!e.ok()) {
          failure = e.status().WithContext("viseme mode archive");
          subscriber->Stop();
          return;
        }
        viseme_encoder = std::move(*e);
        proto::StreamHeader archive_header = viseme_encoder->header();
        if (header.has_audio()) *archive_header.mutable_audio() = header.audio();
        Result<std::unique_ptr<ArchiveWriter>> w =
            ArchiveWriter::Open(archive_path, archive_header);
        if (!w.ok()) {
          failure = w.status();
          subscriber->Stop();
          return;
        }
        writer = std::move(*w);
      }
      current_header = header;
      viseme_library_bytes = header.visemes().library().size();
      viseme_frame_bytes = viseme_frames = 0;
      return;
    }
    visemes.reset();
    viseme_library_bytes = 0;  // a video stream: no viseme summary
    if (Status s = ValidateStreamHeader(header); !s.ok()) {
      failure = s.WithContext("stream header");
      subscriber->Stop();
      return;
    }
    if (!archive_path.empty()) {
      if (writer) {
        if (header.SerializeAsString() != current_header.SerializeAsString()) {
          failure = Unsupported("the stream header changed; an archive holds one stream");
          subscriber->Stop();
        }
        return;
      }
      Result<std::unique_ptr<ArchiveWriter>> w = ArchiveWriter::Open(archive_path, header);
      if (!w.ok()) {
        failure = w.status();
        subscriber->Stop();
        return;
      }
      writer = std::move(*w);
    }
    if (!out_dir.empty()) {
      Result<std::unique_ptr<FrameDecoder>> d = FrameDecoder::Create(header);
      if (!d.ok()) {
        failure = d.status();
        subscriber->Stop();
        return;
      }
      decoder = std::move(*d);
      params = StreamParamsFromHeader(header);
      if (header.mesh().max_edge_mm() > 0) triangulation.max_edge_mm = header.mesh().max_edge_mm();
    }
    current_header = header;
  };
  callbacks.on_frame = [&](proto::FramePacket& packet) {
    const int64_t latency_us = UnixMicros() - packet.header().timestamp_us();
    if (latency_us >= 0 && latency_us < 60 * 1000000LL) {
      const double ms = static_cast<double>(latency_us) / 1000.0;
      window_latency_sum += ms;
      window_latency_max = std::max(window_latency_max, ms);
      ++window_latency_n;
    }
    ++window_frames;
    if (visemes) {
      proto::Envelope envelope;
      *envelope.mutable_frame() = packet;
      viseme_frame_bytes += kFrameLengthBytes + envelope.ByteSizeLong();
      ++viseme_frames;
      VisemeFrameInfo info;
      const Status s = visemes->Accept(packet, &info);
      if (!s.ok() && s.code() != StatusCode::kNeedMoreInput) {
        std::fprintf(stderr, "facecast subscribe: frame %u not decoded: %s\n",
                     packet.header().frame_index(), s.message().c_str());
      } else if (s.ok()) {
        if (!stats_only) {
          Result<EllipsoidFrame> frame = visemes->Synthesise(info);
          if (!frame.ok()) {
            failure = frame.status().WithContext("viseme synthesis");
            subscriber->Stop();
            return;
          }
          if (!out_dir.empty() && !write_mesh(*frame)) {
            subscriber->Stop();
            return;
          }
          if (viseme_encoder) {
            // The archive's frames count from 0: audio keeps its place relative to its frame.
            const int64_t shift = std::llround(static_cast<double>(info.pts - viseme_encoder_pts) *
                                               viseme_samples_per_frame);
            for (AudioPacket& a : info.audio) a.pts -= shift;
            const int64_t audio_pts = info.audio.empty() ? 0 : info.audio.front().pts;
            viseme_audio[viseme_encoder_pts++] = {audio_pts, std::move(info.audio)};
            Status e = viseme_encoder->SendFrame(&*frame);
            if (e.ok()) e = drain_viseme_encoder();
            if (!e.ok()) {
              failure = e.WithContext("viseme mode archive");
              subscriber->Stop();
              return;
            }
          }
        }
      }
    } else if (writer) {
      if (Status s =
              writer->Write(TakeEncodedFrame(&packet, current_header.audio().frame_samples()));
          !s.ok()) {
        failure = s;
        subscriber->Stop();
      }
    } else if (decoder) {
      Status s = decoder->SendFrame(TakeEncodedFrame(&packet));
      if (!s.ok()) {
        std::fprintf(stderr, "facecast subscribe: frame not decoded: %s\n", s.message().c_str());
        return;
      }
      EllipsoidFrame frame;
      while (decoder->ReceiveFrame(&frame).ok()) {
        if (!write_mesh(frame)) {
          subscriber->Stop();
          return;
        }
      }
    }
    const Clock::time_point now = Clock::now();
    if ((visemes ? stats_only : !writer && !decoder) &&
        now - window_start >= std::chrono::seconds(1)) {
      const double dt = std::chrono::duration<double>(now - window_start).count();
      const uint64_t bytes = subscriber->stats().bytes.load();
      std::printf(
          "t_s=%.1f fps=%.1f kbit_s=%.1f latency_ms_mean=%.1f latency_ms_max=%.1f frames=%llu "
          "gaps=%llu skipped=%llu reconnects=%llu\n",
          std::chrono::duration<double>(now - run_start).count(), window_frames / dt,
          8.0 * static_cast<double>(bytes - window_bytes_base) / dt / 1000.0,
          window_latency_n ? window_latency_sum / static_cast<double>(window_latency_n) : 0.0,
          window_latency_max, static_cast<unsigned long long>(subscriber->stats().frames.load()),
          static_cast<unsigned long long>(subscriber->stats().gaps.load()),
          static_cast<unsigned long long>(subscriber->stats().skipped.load()),
          static_cast<unsigned long long>(subscriber->stats().reconnects.load()));
      std::fflush(stdout);
      window_start = now;
      window_frames = 0;
      window_bytes_base = bytes;
      window_latency_sum = window_latency_max = 0;
      window_latency_n = 0;
    }
  };
  const bool stop_at_end = seconds < 0 || args.Has("--until-end");
  callbacks.on_end = [&](const proto::EndOfStream& end) {
    std::fprintf(stderr, "facecast subscribe: stream ended (%s) after pts %lld\n",
                 end.reason().c_str(), static_cast<long long>(end.last_pts()));
    if (stop_at_end) subscriber->Stop();
  };
  callbacks.on_disconnect = [&](const Status& status, bool will_retry) {
    if (will_retry)
      std::fprintf(stderr, "facecast subscribe: %s; reconnecting\n", status.message().c_str());
  };
  subscriber = std::make_unique<Subscriber>(options, callbacks);
  const Clock::time_point until =
      seconds < 0 ? Clock::time_point::max()
                  : Clock::now() + std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6));
  Status s = subscriber->Run(until);
  if (viseme_encoder && failure.ok()) {
    Status e = viseme_encoder->SendFrame(nullptr);
    if (e.ok()) e = drain_viseme_encoder();
    if (!e.ok()) failure = e.WithContext("viseme mode archive");
  }
  if (writer) {
    if (Status c = writer->Close(); !c.ok() && failure.ok()) failure = c;
  }
  const SubscriberStats& st = subscriber->stats();
  std::fprintf(stderr,
               "facecast subscribe: frames=%llu keyframes=%llu gaps=%llu skipped=%llu "
               "keyframe_requests=%llu reconnects=%llu meshes=%llu\n",
               static_cast<unsigned long long>(st.frames.load()),
               static_cast<unsigned long long>(st.keyframes.load()),
               static_cast<unsigned long long>(st.gaps.load()),
               static_cast<unsigned long long>(st.skipped.load()),
               static_cast<unsigned long long>(st.keyframe_requests.load()),
               static_cast<unsigned long long>(st.reconnects.load()),
               static_cast<unsigned long long>(meshes));
  if (viseme_library_bytes > 0) {
    // Steady state: the frame messages after the (last) header, over the frames' duration.
    const double stream_s =
        static_cast<double>(viseme_frames) / (visemes ? visemes->frame_rate() : 25.0);
    const uint64_t bytes = viseme_frame_bytes;
    std::fprintf(stderr,
                 "facecast subscribe: viseme mode: library_bytes=%zu frames=%llu frame_bytes=%llu "
                 "seconds=%.2f kbit_s=%.2f\n",
                 viseme_library_bytes, static_cast<unsigned long long>(viseme_frames),
                 static_cast<unsigned long long>(bytes), stream_s,
                 stream_s > 0 ? 8.0 * static_cast<double>(bytes) / stream_s / 1000.0 : 0.0);
  }
  if (!failure.ok()) return Fail("subscribe", failure.message());
  if (!s.ok()) return Fail("subscribe", s.message());
  return 0;
}

}  // namespace facecast::client
