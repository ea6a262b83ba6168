// Viseme mode on the live stream (issue 7): the packetiser and receiver on their own, then
// through a real server on loopback (API and the publish/subscribe commands): bit-identical
// synthesis at the subscriber, audio with its pts, late joiners starting at a keyframe,
// corrupt libraries and truncated packets refused, and the steady-state bit rate measured
// from the bytes on the wire.
#include "facecast/client/viseme_mode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <random>
#include <thread>

#include "../synthesis/synthesis_test_util.h"
#include "commands.h"
#include "facecast/capture/procedural_head.h"
#include "facecast/capture/speech/espeak.h"
#include "facecast/client/client.h"
#include "facecast/codec/archive.h"
#include "facecast/codec/decoder.h"
#include "facecast/codec/framing.h"
#include "facecast/server/server.h"
#include "test_support.h"

namespace facecast::client {
namespace {

using namespace facecast::server::testing;  // NOLINT

constexpr char kSentence[] = "Hello, would you like a cup of coffee?";

// Built once: a small library from the viseme-driven head saying every viseme, a sentence
// spoken by espeak-ng (WAV + its true timing) and the publisher's performance of it.
struct Shared {
  std::string error;
  std::string library_path, wav_path;
  std::vector<uint8_t> library_bytes;
  VisemeTimeline truth;  // espeak-ng's own phoneme timing of the sentence
  VisemePerformance performance;
};

const Shared& GetShared() {
  static const Shared* shared = [] {
    auto* s = new Shared();
    std::vector<Viseme> all;
    for (int v = 1; v < kVisemeCount; ++v) all.push_back(static_cast<Viseme>(v));
    const VisemeTimeline training = testing::TimelineOf(all);
    const ProceduralHeadOptions options = testing::SmallTalkingHead(training);
    const ProceduralHead head(options);
    const std::vector<EllipsoidFrame> frames =
        testing::Render(head, static_cast<int>(std::ceil(training.back().end_s * 25)));
    Result<VisemeLibrary> library =
        BuildVisemeLibrary(frames, training, options.range_mm, options.map);
    if (!library.ok()) {
      s->error = "library: " + library.status().message();
      return s;
    }
    Result<std::vector<uint8_t>> bytes = EncodeVisemeLibrary(*library);
    if (!bytes.ok()) {
      s->error = bytes.status().message();
      return s;
    }
    s->library_bytes = *bytes;
    const std::filesystem::path tmp(::testing::TempDir());
    s->library_path = (tmp / "facecast_viseme_mode.fcvl").string();
    s->wav_path = (tmp / "facecast_viseme_mode.wav").string();
    if (Status saved = SaveVisemeLibrary(s->library_path, *library); !saved.ok()) {
      s->error = saved.message();
      return s;
    }
    Result<SpokenText> spoken = SpeakText(kSentence);
    if (!spoken.ok()) {
      s->error = "espeak-ng: " + spoken.status().message();
      return s;
    }
    s->truth = VisemesFromPhonemes(spoken->phonemes);
    if (Status w = WriteWav(s->wav_path, spoken->audio); !w.ok()) {
      s->error = w.message();
      return s;
    }
    // What `publish --source visemes` does: PocketSphinx aligns the transcript.
    Result<VisemePerformance> performance =
        LoadVisemePerformance(s->wav_path, s->library_path, kSentence, true, nullptr);
    if (!performance.ok()) {
      s->error = "performance: " + performance.status().message();
      return s;
    }
    s->performance = std::move(*performance);
    return s;
  }();
  return *shared;
}

std::unique_ptr<VisemeStreamSource> MakeSource(bool with_audio = true) {
  VisemePerformance performance = GetShared().performance;
  if (!with_audio) performance.audio.samples.clear();  // the timing rule does not depend on it
  Result<std::unique_ptr<VisemeStreamSource>> source =
      VisemeStreamSource::Create(std::move(performance));
  EXPECT_TRUE(source.ok()) << source.status().message();
  return source.ok() ? std::move(*source) : nullptr;
}

std::vector<proto::FramePacket> AllFrames(VisemeStreamSource* source) {
  std::vector<proto::FramePacket> frames;
  while (!source->done()) frames.push_back(source->Next().value());
  return frames;
}

bool SameMaps(const EllipsoidFrame& a, const EllipsoidFrame& b) {
  return a.displacement.pixels == b.displacement.pixels && a.texture.pixels == b.texture.pixels;
}

void ExpectSameTimeline(const VisemeTimeline& a, const VisemeTimeline& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t n = 0; n < a.size(); ++n) {
    EXPECT_EQ(a[n].viseme, b[n].viseme) << n;
    EXPECT_EQ(a[n].start_s, b[n].start_s) << n;
    EXPECT_EQ(a[n].end_s, b[n].end_s) << n;
  }
}

// A local synthesiser on the receiver's library (a copy).
VisemeSynthesiser LocalSynthesiser(const VisemeReceiver& receiver) {
  return VisemeSynthesiser::Create(receiver.library(), SynthesisOptions{}).value();
}

EllipsoidFrame LocalFrame(VisemeSynthesiser* synthesiser, const VisemeTimeline& timeline,
                          int index) {
  return synthesiser
      ->Frame(timeline, static_cast<uint32_t>(index), synthesiser->library().ellipsoid, Pose{})
      .value();
}

// ---------------------------------------------------------------------------------------
// Without a server.

TEST(VisemeModeStream, HeaderFramesAndTimelineRoundTrip) {
  ASSERT_EQ(GetShared().error, "");
  auto source = MakeSource();
  ASSERT_TRUE(source);
  const proto::StreamHeader& header = source->header();
  EXPECT_TRUE(IsVisemeModeHeader(header));
  EXPECT_FALSE(header.has_displacement());
  EXPECT_FALSE(header.has_texture());
  EXPECT_TRUE(header.has_audio());
  EXPECT_EQ(header.gop_size(), 25u);
  EXPECT_EQ(header.visemes().library().size(), GetShared().library_bytes.size());
  const std::vector<proto::FramePacket> frames = AllFrames(source.get());
  ASSERT_EQ(static_cast<int>(frames.size()), source->frame_count());
  ASSERT_GT(frames.size(), 40u);  // the sentence lasts about 2 s
  auto receiver = VisemeReceiver::Create(header);
  ASSERT_TRUE(receiver.ok()) << receiver.status().message();
  size_t audio_packets = 0;
  for (size_t f = 0; f < frames.size(); ++f) {
    EXPECT_EQ(frames[f].header().keyframe(), f % 25 == 0) << f;
    EXPECT_FALSE(frames[f].header().has_pose()) << "the pose travels in the viseme packet";
    VisemeFrameInfo info;
    ASSERT_TRUE((*receiver)->Accept(frames[f], &info).ok()) << f;
    EXPECT_EQ(info.pts, static_cast<int64_t>(f));
    for (const AudioPacket& a : info.audio) {
      ASSERT_LT(audio_packets, source->audio_packets().size());
      EXPECT_EQ(a.pts, source->audio_packets()[audio_packets].pts);
      EXPECT_EQ(a.data, source->audio_packets()[audio_packets].data);
      ++audio_packets;
    }
    // The pose arrives quantised to 1e-4 rad and 0.05 mm.
    const Pose sent = source->PoseOf(static_cast<int>(f));
    EXPECT_LE((info.pose.rotation - sent.rotation).cwiseAbs().maxCoeff(), 0.5e-4 + 1e-12);
    EXPECT_LE((info.pose.translation_mm - sent.translation_mm).cwiseAbs().maxCoeff(), 0.025 + 1e-9);
  }
  EXPECT_EQ(audio_packets, source->audio_packets().size());
  ExpectSameTimeline((*receiver)->timeline(), source->timeline());
  EXPECT_EQ(source->deferred_events(), 0);
}

// A receiver that starts at a keyframe anywhere (a late joiner, or one recovering from a
// gap) picks the same visemes and weights as one that saw the whole stream, for every frame
// from there on, and synthesises the same maps.
TEST(VisemeModeStream, AReceiverCanStartAtAnyKeyframe) {
  ASSERT_EQ(GetShared().error, "");
  auto full_source = MakeSource();
  ASSERT_TRUE(full_source);
  const std::vector<proto::FramePacket> frames = AllFrames(full_source.get());
  auto full = VisemeReceiver::Create(full_source->header()).value();
  for (const proto::FramePacket& f : frames) ASSERT_TRUE(full->Accept(f, nullptr).ok());
  VisemeSynthesiser sampler = LocalSynthesiser(*full);
  const int n = static_cast<int>(frames.size());
  for (int start = 1; start < n; ++start) {
    auto source = MakeSource(false);
    for (int f = 0; f < start; ++f) ASSERT_TRUE(source->Next().ok());
    auto late = VisemeReceiver::Create(source->header()).value();
    for (int f = start; f < n; ++f) {
      proto::FramePacket packet = source->Next(f == start).value();
      if (f == start && !frames[static_cast<size_t>(start - 1)].header().keyframe()) {
        // Frames before the keyframe are skipped.
        EXPECT_EQ(late->Accept(frames[static_cast<size_t>(start - 1)], nullptr).code(),
                  StatusCode::kNeedMoreInput);
      }
      ASSERT_TRUE(late->Accept(packet, nullptr).ok()) << "start " << start << " frame " << f;
      const SynthesisSample a = sampler.Sample(late->timeline(), f / 25.0);
      const SynthesisSample b = sampler.Sample(full->timeline(), f / 25.0);
      ASSERT_TRUE(a.from == b.from && a.to == b.to && a.weight == b.weight)
          << "start " << start << " frame " << f;
    }
    if (start == 7 || start == 25 || start == n - 1) {
      VisemeFrameInfo info;
      info.pts = n - 1;
      EllipsoidFrame mine = late->Synthesise(info).value();
      EllipsoidFrame theirs = full->Synthesise(info).value();
      EXPECT_TRUE(SameMaps(mine, theirs)) << "start " << start;
    }
  }
}

TEST(VisemeModeStream, CorruptLibrariesAreRefusedClearly) {
  ASSERT_EQ(GetShared().error, "");
  auto source = MakeSource();
  ASSERT_TRUE(source);
  const proto::StreamHeader good = source->header();
  ASSERT_TRUE(VisemeReceiver::Create(good).ok());
  auto with_library = [&](std::string bytes) {
    proto::StreamHeader h = good;
    h.mutable_visemes()->set_library(std::move(bytes));
    return VisemeReceiver::Create(h);
  };
  const std::string library = good.visemes().library();
  // Truncated, a flipped byte in the compressed data, bad magic, empty, oversized maps.
  for (size_t cut : {size_t{0}, size_t{10}, size_t{71}, library.size() / 2, library.size() - 1}) {
    auto r = with_library(library.substr(0, cut));
    ASSERT_FALSE(r.ok()) << cut;
    EXPECT_EQ(r.status().message().rfind("viseme library", 0), 0u) << r.status().message();
  }
  std::string flipped = library;
  flipped[library.size() / 2] = static_cast<char>(flipped[library.size() / 2] ^ 0x5a);
  EXPECT_FALSE(with_library(flipped).ok());
  std::string magic = library;
  magic[0] = 'X';
  auto bad_magic = with_library(magic);
  ASSERT_FALSE(bad_magic.ok());
  EXPECT_NE(bad_magic.status().message().find("bad magic"), std::string::npos);
  std::string huge = library;
  huge[8] = '\x00';
  huge[9] = '\x04';  // map width 1024: over the receiver's 512 before anything is inflated
  auto too_big = with_library(huge);
  ASSERT_FALSE(too_big.ok());
  EXPECT_EQ(too_big.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(too_big.status().message().find("exceeds this receiver's limits"), std::string::npos);
  // The header around it.
  proto::StreamHeader h = good;
  h.set_format_version(2);
  EXPECT_EQ(VisemeReceiver::Create(h).status().code(), StatusCode::kUnsupported);
  h = good;
  h.mutable_displacement()->set_width(96);
  EXPECT_FALSE(VisemeReceiver::Create(h).ok());
  h = good;
  h.mutable_map()->set_width(h.map().width() + 1);
  EXPECT_FALSE(VisemeReceiver::Create(h).ok());
  h = good;
  h.mutable_frame_rate()->set_num(0);
  EXPECT_FALSE(VisemeReceiver::Create(h).ok());
  h = good;
  h.clear_visemes();
  EXPECT_FALSE(VisemeReceiver::Create(h).ok());
}

// A truncated packet is refused with a message; the receiver skips to the next keyframe and
// synthesises correct frames from there. Random packets never crash it.
TEST(VisemeModeStream, BadPacketsAreRefusedAndTheReceiverRecovers) {
  ASSERT_EQ(GetShared().error, "");
  auto source = MakeSource();
  ASSERT_TRUE(source);
  std::vector<proto::FramePacket> frames = AllFrames(source.get());
  auto full = VisemeReceiver::Create(source->header()).value();
  for (const proto::FramePacket& f : frames) ASSERT_TRUE(full->Accept(f, nullptr).ok());
  auto receiver = VisemeReceiver::Create(source->header()).value();
  for (int f = 0; f < 5; ++f)
    ASSERT_TRUE(receiver->Accept(frames[static_cast<size_t>(f)], nullptr).ok());
  proto::FramePacket cut = frames[5];
  cut.set_visemes(cut.visemes().substr(0, cut.visemes().size() - 1));
  const Status truncated = receiver->Accept(cut, nullptr);
  EXPECT_EQ(truncated.code(), StatusCode::kInvalidData);
  EXPECT_NE(truncated.message().find("viseme packet"), std::string::npos) << truncated.message();
  for (int f = 6; f < 25; ++f)
    EXPECT_EQ(receiver->Accept(frames[static_cast<size_t>(f)], nullptr).code(),
              StatusCode::kNeedMoreInput);
  proto::FramePacket empty = frames[25];  // a keyframe without its viseme packet
  empty.clear_visemes();
  EXPECT_EQ(receiver->Accept(empty, nullptr).code(), StatusCode::kInvalidData);
  VisemeFrameInfo info;
  for (size_t f = 25; f < frames.size(); ++f) {
    ASSERT_TRUE(receiver->Accept(frames[f], &info).ok()) << f;
    if (f == 31) {
      EXPECT_TRUE(SameMaps(receiver->Synthesise(info).value(), full->Synthesise(info).value()));
    }
  }
  EXPECT_EQ(receiver->bad_packets(), 2u);
  EXPECT_EQ(receiver->frames_skipped(), 19u);

  std::mt19937 random(7);
  for (int trial = 0; trial < 2000; ++trial) {
    proto::FramePacket packet =
        frames[static_cast<size_t>(trial % 3 == 0 ? 0 : trial % frames.size())];
    std::string bytes = packet.visemes();
    if (trial % 2) {
      bytes.resize(random() % 40);
      for (char& c : bytes) c = static_cast<char>(random());
    } else {
      bytes[random() % bytes.size()] = static_cast<char>(random());
    }
    packet.set_visemes(bytes);
    packet.mutable_header()->set_keyframe(trial % 3 == 0);
    (void)receiver->Accept(packet, &info);  // any outcome but a crash
  }
}

// ---------------------------------------------------------------------------------------
// Through a real server on loopback.

class VisemeModeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(GetShared().error, "");
    auto s = server::Server::Create(TestOptions());
    ASSERT_TRUE(s.ok());
    server_ = std::move(*s);
    ASSERT_TRUE(server_->Start().ok());
    address_ = "127.0.0.1:" + std::to_string(server_->port());
  }
  void TearDown() override {
    if (server_) server_->Stop();
  }
  double Metric(const char* name) { return MetricValue(server_->MetricsText(), name); }
  ClientOptions Options(const std::string& room, proto::Role role) {
    ClientOptions o;
    o.server = address_;
    o.room = room;
    o.token = Token(room, role);
    o.reconnect = false;
    return o;
  }

  std::unique_ptr<server::Server> server_;
  std::string address_;
};

// What one API subscriber saw: the header and every frame.
struct Received {
  std::mutex mutex;
  proto::StreamHeader header;
  std::vector<proto::FramePacket> frames;
  bool ended = false;
};

// Starts an API subscriber on its own thread; it stops at the end of the stream (or 60 s).
std::thread RunSubscriber(const ClientOptions& options, Received* received,
                          std::unique_ptr<Subscriber>* holder) {
  SubscriberCallbacks callbacks;
  callbacks.on_header = [received](const proto::StreamHeader& h) {
    std::lock_guard<std::mutex> lock(received->mutex);
    received->header = h;
  };
  callbacks.on_frame = [received](proto::FramePacket& f) {
    std::lock_guard<std::mutex> lock(received->mutex);
    received->frames.push_back(f);
  };
  callbacks.on_end = [received, holder](const proto::EndOfStream&) {
    {
      std::lock_guard<std::mutex> lock(received->mutex);
      received->ended = true;
    }
    (*holder)->Stop();
  };
  *holder = std::make_unique<Subscriber>(options, callbacks);
  return std::thread([holder] {
    (void)(*holder)->Run(std::chrono::steady_clock::now() + std::chrono::seconds(60));
  });
}

struct MapError {
  double face_mm = 0, mouth_mm = 0, psnr_db = 0, mouth_psnr_db = 0;
};

// Geometric RMS over the face (pixels measured in both) and the mouth region, texture PSNR
// over the whole map and the mouth, as `facecast eval speech` measures it.
MapError Compare(const EllipsoidFrame& a, const EllipsoidFrame& video, double range_mm,
                 const std::vector<uint8_t>& map_mouth, const std::vector<uint8_t>& tex_mouth) {
  const DisplacementQuantiser quantiser(range_mm);
  const DisplacementMap da = quantiser.Unpack(a.displacement),
                        dv = quantiser.Unpack(video.displacement);
  double face = 0, mouth = 0, tex = 0, tex_m = 0;
  int64_t nf = 0, nm = 0, nt = 0, ntm = 0;
  for (size_t n = 0; n < da.mask.size(); ++n) {
    if (!da.mask[n] || !dv.mask[n]) continue;
    const double e = da.distance_mm[n] - dv.distance_mm[n];
    face += e * e;
    ++nf;
    if (map_mouth[n]) {
      mouth += e * e;
      ++nm;
    }
  }
  for (size_t n = 0; n < tex_mouth.size(); ++n)
    for (int c = 0; c < 3; ++c) {
      const double e =
          static_cast<double>(a.texture.pixels[3 * n + c]) - video.texture.pixels[3 * n + c];
      tex += e * e;
      ++nt;
      if (tex_mouth[n]) {
        tex_m += e * e;
        ++ntm;
      }
    }
  auto psnr = [](double sum, int64_t count) {
    const double mse = sum / static_cast<double>(std::max<int64_t>(count, 1));
    return mse > 0 ? 10 * std::log10(255.0 * 255.0 / mse) : 99.0;
  };
  return {std::sqrt(face / std::max<int64_t>(nf, 1)), std::sqrt(mouth / std::max<int64_t>(nm, 1)),
          psnr(tex, nt), psnr(tex_m, ntm)};
}

// The publisher (API) sends 30 frames, a late subscriber joins, the rest follows. The first
// subscriber's frames equal a local synthesis of the decoded timeline bit for bit, the audio
// arrives with its pts, the late joiner starts at the keyframe of frame 25, and the bytes on
// the wire after the header stay within 32 kbit/s.
TEST_F(VisemeModeTest, RelayedThroughTheServer) {
  auto source = MakeSource();
  ASSERT_TRUE(source);
  const int n = source->frame_count();
  ASSERT_GT(n, 40);
  Received first, late;
  std::unique_ptr<Subscriber> first_sub, late_sub;
  std::thread first_thread =
      RunSubscriber(Options("vis", proto::ROLE_SUBSCRIBE), &first, &first_sub);
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_subscribers") == 1; }));
  auto publisher = Publisher::Connect(Options("vis", proto::ROLE_PUBLISH));
  ASSERT_TRUE(publisher.ok()) << publisher.status().message();
  ASSERT_TRUE((*publisher)->SendHeader(source->header()).ok());
  for (int f = 0; f < 30; ++f)
    ASSERT_TRUE((*publisher)->SendFramePacket(source->Next().value()).ok());
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_received_frames_total") == 30; }));
  std::thread late_thread = RunSubscriber(Options("vis", proto::ROLE_SUBSCRIBE), &late, &late_sub);
  ASSERT_TRUE(WaitUntil([&] { return Metric("facecast_subscribers") == 2; }));
  ASSERT_TRUE(WaitUntil([&] {
    std::lock_guard<std::mutex> lock(late.mutex);
    return !late.frames.empty() && late.frames.size() >= 5;
  }));
  while (!source->done()) ASSERT_TRUE((*publisher)->SendFramePacket(source->Next().value()).ok());
  ASSERT_TRUE((*publisher)->SendEndOfStream("source finished", n - 1).ok());
  first_thread.join();
  late_thread.join();
  ASSERT_TRUE(first.ended);
  ASSERT_TRUE(late.ended);

  // The first subscriber: everything, in order.
  ASSERT_EQ(static_cast<int>(first.frames.size()), n);
  auto receiver = VisemeReceiver::Create(first.header);
  ASSERT_TRUE(receiver.ok()) << receiver.status().message();
  std::vector<EllipsoidFrame> synthesised;
  size_t audio_index = 0;
  for (int f = 0; f < n; ++f) {
    VisemeFrameInfo info;
    ASSERT_TRUE((*receiver)->Accept(first.frames[static_cast<size_t>(f)], &info).ok()) << f;
    for (const AudioPacket& a : info.audio) {
      ASSERT_LT(audio_index, source->audio_packets().size());
      EXPECT_EQ(a.pts, source->audio_packets()[audio_index].pts);
      EXPECT_EQ(a.data, source->audio_packets()[audio_index].data);
      ++audio_index;
    }
    synthesised.push_back((*receiver)->Synthesise(info).value());
  }
  EXPECT_EQ(audio_index, source->audio_packets().size());
  ExpectSameTimeline((*receiver)->timeline(), source->timeline());
  VisemeSynthesiser local = LocalSynthesiser(**receiver);
  for (int f = 0; f < n; ++f)
    EXPECT_TRUE(SameMaps(synthesised[static_cast<size_t>(f)],
                         LocalFrame(&local, (*receiver)->timeline(), f)))
        << "frame " << f;

  // The late joiner: the server's GOP cache starts it at the keyframe of frame 25.
  ASSERT_FALSE(late.frames.empty());
  EXPECT_EQ(late.frames.front().header().pts(), 25);
  EXPECT_TRUE(late.frames.front().header().keyframe());
  EXPECT_EQ(static_cast<int>(late.frames.size()), n - 25);
  auto late_receiver = VisemeReceiver::Create(late.header).value();
  for (const proto::FramePacket& packet : late.frames) {
    VisemeFrameInfo info;
    ASSERT_TRUE(late_receiver->Accept(packet, &info).ok()) << packet.header().pts();
    EXPECT_TRUE(SameMaps(late_receiver->Synthesise(info).value(),
                         synthesised[static_cast<size_t>(info.pts)]))
        << "late joiner, frame " << info.pts;
  }

  // Steady-state rate: the frame messages after the header, each as the server relays it
  // (length prefix + Envelope): exactly what the publisher wrote for its frames.
  uint64_t frame_bytes = 0;
  for (const proto::FramePacket& packet : first.frames) {
    proto::Envelope envelope;
    *envelope.mutable_frame() = packet;
    frame_bytes += FrameMessage(envelope).size();
  }
  EXPECT_EQ(frame_bytes, (*publisher)->stats().bytes_sent);
  const double seconds = n / 25.0;
  const double kbps = 8.0 * static_cast<double>(frame_bytes) / seconds / 1000.0;
  uint64_t audio_bytes = 0, viseme_bytes = 0;
  for (const AudioPacket& a : source->audio_packets()) audio_bytes += a.data.size();
  for (const proto::FramePacket& packet : first.frames) viseme_bytes += packet.visemes().size();
  const double audio_kbps = 8.0 * static_cast<double>(audio_bytes) / seconds / 1000.0;
  const double viseme_kbps = 8.0 * static_cast<double>(viseme_bytes) / seconds / 1000.0;
  std::printf(
      "viseme mode on the wire: library %zu bytes once, then %llu bytes in %d frames "
      "(%.2f s): %.2f kbit/s = Opus %.2f + viseme packets %.2f + framing %.2f\n",
      first.header.visemes().library().size(), static_cast<unsigned long long>(frame_bytes), n,
      seconds, kbps, audio_kbps, viseme_kbps, kbps - audio_kbps - viseme_kbps);
  RecordProperty("viseme_mode_kbit_per_s", std::to_string(kbps));
  EXPECT_LE(kbps, 32.0);
  EXPECT_GT(kbps, audio_kbps);

  // Error against the full 3D video of the same performance: the head saying the sentence
  // with espeak-ng's true timing (what a lossless 3D video stream would deliver).
  const ProceduralHeadOptions head_options = testing::SmallTalkingHead(GetShared().truth);
  const ProceduralHead head(head_options);
  const std::vector<uint8_t> map_mouth = ProceduralHead::MouthRegion(
      head_options.map, head_options.map.width, head_options.map.height);
  const std::vector<uint8_t> tex_mouth = ProceduralHead::MouthRegion(
      head_options.map, head_options.texture_width, head_options.texture_height);
  VisemeTimeline neutral = {{Viseme::kSilence, 0.0, n / 25.0}};
  VisemeTimeline truth_ms = GetShared().truth;
  MapError mode, ideal, still;
  for (int f = 0; f < n; ++f) {
    const EllipsoidFrame video = head.Frame(static_cast<uint32_t>(f));
    const double range = head_options.range_mm;
    const MapError e[3] = {
        Compare(synthesised[static_cast<size_t>(f)], video, range, map_mouth, tex_mouth),
        Compare(LocalFrame(&local, truth_ms, f), video, range, map_mouth, tex_mouth),
        Compare(LocalFrame(&local, neutral, f), video, range, map_mouth, tex_mouth)};
    MapError* sums[3] = {&mode, &ideal, &still};
    for (int m = 0; m < 3; ++m) {
      sums[m]->face_mm += e[m].face_mm / n;
      sums[m]->mouth_mm += e[m].mouth_mm / n;
      sums[m]->psnr_db += e[m].psnr_db / n;
      sums[m]->mouth_psnr_db += e[m].mouth_psnr_db / n;
    }
  }
  const char* names[3] = {"viseme mode (PocketSphinx timing)", "synthesis, espeak-ng timing",
                          "neutral face (V_0 held)"};
  const MapError* rows[3] = {&mode, &ideal, &still};
  for (int m = 0; m < 3; ++m)
    std::printf(
        "error vs full 3D video, %-34s face %.3f mm, mouth %.3f mm, PSNR %.2f dB, mouth %.2f dB\n",
        names[m], rows[m]->face_mm, rows[m]->mouth_mm, rows[m]->psnr_db, rows[m]->mouth_psnr_db);
  EXPECT_LT(mode.mouth_mm, still.mouth_mm);
  EXPECT_GT(mode.mouth_psnr_db, still.mouth_psnr_db);
}

// The commands: subscribe --out, --archive and --stats while publish --source visemes runs
// in real time. The meshes and the lossless archive hold the synthesised frames; the archive
// carries the audio; every subscriber reports the steady-state rate.
TEST_F(VisemeModeTest, PublishAndSubscribeCommands) {
  auto source = MakeSource();
  ASSERT_TRUE(source);
  const int n = source->frame_count();
  const std::filesystem::path tmp(::testing::TempDir());
  const std::filesystem::path dir = tmp / "facecast_viseme_meshes";
  const std::string archive = (tmp / "facecast_viseme.mkv").string();
  std::filesystem::remove_all(dir);
  std::filesystem::remove(archive);
  const std::string sub_token = Token("cmd", proto::ROLE_SUBSCRIBE);
  int rc[3] = {-1, -1, -1};
  ::testing::internal::CaptureStderr();
  std::thread meshes([&] {
    rc[0] = Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "cmd",
                                         "--token", sub_token, "--out", dir.string()});
  });
  std::thread muxer([&] {
    rc[1] = Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "cmd",
                                         "--token", sub_token, "--archive", archive});
  });
  std::thread stats([&] {
    rc[2] = Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "cmd",
                                         "--token", sub_token, "--stats"});
  });
  const bool all_there = WaitUntil([&] { return Metric("facecast_subscribers") == 3; });
  const int publish_rc =
      all_there
          ? Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "cmd", "--token",
                                       Token("cmd", proto::ROLE_PUBLISH), "--source", "visemes",
                                       "--audio", GetShared().wav_path, "--library",
                                       GetShared().library_path, "--transcript", kSentence})
          : -1;
  if (!all_there) server_->Stop();  // ends the subscribers
  meshes.join();
  muxer.join();
  stats.join();
  const std::string err = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(all_there);
  EXPECT_EQ(publish_rc, 0) << err;
  EXPECT_EQ(rc[0], 0) << err;
  EXPECT_EQ(rc[1], 0) << err;
  EXPECT_EQ(rc[2], 0) << err;

  size_t plys = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (entry.path().extension() == ".ply" && entry.file_size() > 1000) ++plys;
  EXPECT_EQ(static_cast<int>(plys), n);

  // Every subscriber's summary: three lines, each within the budget.
  int summaries = 0;
  for (size_t at = err.find("viseme mode: library_bytes="); at != std::string::npos;
       at = err.find("viseme mode: library_bytes=", at + 1)) {
    const size_t k = err.find("kbit_s=", at);
    ASSERT_NE(k, std::string::npos);
    const double kbps = std::atof(err.c_str() + k + 7);
    EXPECT_GT(kbps, 10.0);
    EXPECT_LE(kbps, 32.0);
    ++summaries;
  }
  EXPECT_EQ(summaries, 3) << err;

  // The archive: lossless, so its decoded maps are the synthesised ones; audio included.
  auto reader = ArchiveReader::Open(archive);
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  ASSERT_TRUE((*reader)->header().has_audio());
  auto decoder = FrameDecoder::Create((*reader)->header());
  ASSERT_TRUE(decoder.ok()) << decoder.status().message();
  auto receiver = VisemeReceiver::Create(source->header()).value();
  VisemeSynthesiser local = LocalSynthesiser(*receiver);
  EncodedFrame coded;
  int frames = 0, same = 0;
  size_t audio = 0;
  while ((*reader)->Read(&coded).ok()) {
    for (const AudioPacket& a : coded.audio) {
      ASSERT_LT(audio, source->audio_packets().size());
      EXPECT_EQ(a.data, source->audio_packets()[audio].data);
      EXPECT_EQ(a.pts, source->audio_packets()[audio].pts);
      ++audio;
    }
    ASSERT_TRUE((*decoder)->SendFrame(coded).ok());
    EllipsoidFrame decoded;
    while ((*decoder)->ReceiveFrame(&decoded).ok()) {
      same += SameMaps(decoded,
                       LocalFrame(&local, source->timeline(), static_cast<int>(decoded.index)));
      ++frames;
    }
  }
  EXPECT_EQ(frames, n);
  EXPECT_EQ(same, n);
  EXPECT_EQ(audio, source->audio_packets().size());
}

// A corrupt library makes `subscribe` exit 1 with a clear message; a truncated viseme packet
// costs the frames up to the next keyframe and nothing else.
TEST_F(VisemeModeTest, CorruptLibraryAndTruncatedPacketThroughTheServer) {
  auto source = MakeSource();
  ASSERT_TRUE(source);
  const int n = source->frame_count();
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / "facecast_viseme_bad";
  std::filesystem::remove_all(dir);

  // 0. The publisher checks its inputs before it connects.
  const std::string wav = GetShared().wav_path, lib = GetShared().library_path;
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(
      Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "bad", "--token", "t",
                                 "--source", "visemes", "--audio", wav, "--library", wav}),
      1);
  EXPECT_EQ(Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "bad", "--token",
                                       "t", "--source", "visemes", "--audio", wav}),
            2);
  EXPECT_EQ(Invoke(tools::RunPublish, {"publish", "--server", address_, "--room", "bad", "--token",
                                       "t", "--source", "synth", "--library", lib}),
            2);
  const std::string usage = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(usage.find("viseme library: not a viseme library"), std::string::npos) << usage;
  EXPECT_NE(usage.find("needs --audio WAV and --library LIB"), std::string::npos) << usage;

  // 1. Corrupt library in the header.
  {
    int rc = -1;
    ::testing::internal::CaptureStderr();
    std::thread sub([&] {
      rc = Invoke(tools::RunSubscribe,
                  {"subscribe", "--server", address_, "--room", "bad", "--token",
                   Token("bad", proto::ROLE_SUBSCRIBE), "--seconds", "30", "--stats"});
    });
    const bool there = WaitUntil([&] { return Metric("facecast_subscribers") == 1; });
    auto publisher = Publisher::Connect(Options("bad", proto::ROLE_PUBLISH));
    if (there && publisher.ok()) {
      proto::StreamHeader header = source->header();
      std::string library = header.visemes().library();
      library.resize(library.size() / 2);
      header.mutable_visemes()->set_library(library);
      EXPECT_TRUE((*publisher)->SendHeader(header).ok());
    } else {
      server_->Stop();
    }
    sub.join();
    const std::string err = ::testing::internal::GetCapturedStderr();
    ASSERT_TRUE(there);
    ASSERT_TRUE(publisher.ok());
    EXPECT_EQ(rc, 1);
    EXPECT_NE(err.find("stream header: viseme library"), std::string::npos) << err;
  }

  // 2. Frame 3's viseme packet truncated: frames 3..24 are lost, 25.. synthesised.
  int rc = -1;
  ::testing::internal::CaptureStderr();
  std::thread sub([&] {
    rc = Invoke(tools::RunSubscribe, {"subscribe", "--server", address_, "--room", "cut", "--token",
                                      Token("cut", proto::ROLE_SUBSCRIBE), "--out", dir.string()});
  });
  const bool there = WaitUntil([&] { return Metric("facecast_subscribers") == 1; });
  auto publisher = Publisher::Connect(Options("cut", proto::ROLE_PUBLISH));
  if (there && publisher.ok()) {
    EXPECT_TRUE((*publisher)->SendHeader(source->header()).ok());
    while (!source->done()) {
      proto::FramePacket packet = source->Next().value();
      if (packet.header().pts() == 3) packet.set_visemes(packet.visemes().substr(0, 2));
      EXPECT_TRUE((*publisher)->SendFramePacket(packet).ok());
    }
    EXPECT_TRUE((*publisher)->SendEndOfStream("source finished", n - 1).ok());
  } else {
    server_->Stop();
  }
  sub.join();
  const std::string err = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(there);
  EXPECT_EQ(rc, 0) << err;
  EXPECT_NE(err.find("frame 3 not decoded: viseme packet"), std::string::npos) << err;
  size_t plys = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    plys += entry.path().extension() == ".ply";
  EXPECT_EQ(static_cast<int>(plys), n - 22);
  EXPECT_FALSE(std::filesystem::exists(dir / "frame_000003.ply"));
  EXPECT_TRUE(std::filesystem::exists(dir / "frame_000025.ply"));
}

}  // namespace
}  // namespace facecast::client
