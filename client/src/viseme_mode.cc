// Viseme mode over the live stream (issue 7): the publisher's packetiser and the receiver's
// synthesis. The timing rule and the keyframe rule are explained in viseme_mode.h.
#include "facecast/client/viseme_mode.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "facecast/capture/procedural_head.h"
#include "facecast/capture/speech/phonemes.h"
#include "facecast/codec/encoder.h"
#include "facecast/model/proto_geometry.h"

namespace facecast::client {
namespace {

constexpr int64_t kMaxTimeMs = 10'000'000;  // the packet format's limit on times (ms)
constexpr size_t kMaxEventsPerPacket = 64;  // the packet format's limit
// The receiver keeps at most this many events; beyond it the older half is dropped (only
// the events around the current frame time matter for synthesis).
constexpr size_t kMaxHeldEvents = 100000;
// Library files from disk: the header must fit one live message (16 MiB) with room to spare.
constexpr uint64_t kMaxLibraryFileBytes = 15u << 20;
// Offsets of the FCVL fields the receiver checks before inflating (docs/synthesis.md).
constexpr size_t kLibraryMapSizeOffset = 8;       // u32 width, u32 height
constexpr size_t kLibraryTextureSizeOffset = 64;  // u32 width, u32 height
constexpr size_t kLibraryFixedHeaderBytes = 72;

double RoundToMs(double seconds) {
  return static_cast<double>(std::llround(seconds * 1000)) / 1000.0;
}

uint32_t ReadU32Le(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 |
         static_cast<uint32_t>(p[2]) << 16 | static_cast<uint32_t>(p[3]) << 24;
}

bool SameMap(const MapGeometry& a, const MapGeometry& b) {
  return a.width == b.width && a.height == b.height && a.theta_min == b.theta_min &&
         a.theta_max == b.theta_max && a.phi_min == b.phi_min && a.phi_max == b.phi_max &&
         a.alpha == b.alpha;
}

bool FinitePose(const Pose& p) { return p.rotation.allFinite() && p.translation_mm.allFinite(); }

// The library's message: "viseme library: ..." for every failure.
Status LibraryError(const Status& s) {
  if (s.message().rfind("viseme library", 0) == 0) return s;
  return s.WithContext("viseme library");
}

}  // namespace

bool IsVisemeModeHeader(const proto::StreamHeader& header) { return header.has_visemes(); }

// ---------------------------------------------------------------------------------------
// Publisher side.

Status VisemeSourceOptions::Validate() const {
  if (frame_rate < 1 || frame_rate > 240)
    return InvalidArgument("viseme mode: frame rate outside 1..240");
  if (keyframe_interval < 1 || keyframe_interval > 10000)
    return InvalidArgument("viseme mode: keyframe interval outside 1..10000");
  if (!(mesh_max_edge_mm > 0 && mesh_max_edge_mm < 1000))
    return InvalidArgument("viseme mode: mesh max edge outside (0, 1000) mm");
  return audio.Validate();
}

Result<VisemePerformance> LoadVisemePerformance(const std::string& audio_path,
                                                const std::string& library_path,
                                                const std::string& transcript, bool moving_head,
                                                std::vector<std::string>* warnings) {
  VisemePerformance performance;
  // The library first (fast), so that a bad one fails before the phoneme analysis.
  std::error_code error;
  const uint64_t size = std::filesystem::file_size(library_path, error);
  if (error) return IoError("cannot read " + library_path + ": " + error.message());
  if (size > kMaxLibraryFileBytes)
    return ResourceExhausted(library_path + ": a library of " + std::to_string(size) +
                             " bytes does not fit a live stream header (at most " +
                             std::to_string(kMaxLibraryFileBytes) + ")");
  std::ifstream in(library_path, std::ios::binary);
  performance.library.resize(static_cast<size_t>(size));
  if (!in || !in.read(reinterpret_cast<char*>(performance.library.data()),
                      static_cast<std::streamsize>(size)))
    return IoError("cannot read " + library_path);
  Result<VisemeLibrary> check =
      DecodeVisemeLibrary(performance.library.data(), performance.library.size());
  if (!check.ok()) return LibraryError(check.status()).WithContext(library_path);

  Result<AudioClip> audio = ReadAudioFile(audio_path);
  if (!audio.ok()) return audio.status().WithContext(audio_path);
  if (audio->samples.empty()) return InvalidData(audio_path + ": the audio has no samples");
  Result<PhonemeAnalysis> analysis = AnalyzePhonemes(*audio, transcript);
  if (!analysis.ok()) return analysis.status().WithContext("phoneme analysis");
  if (warnings)
    for (const std::string& w : analysis->warnings) warnings->push_back(w);
  if (analysis->visemes.empty()) return InvalidData("no phonemes found in the audio");
  performance.timeline = std::move(analysis->visemes);
  performance.audio = std::move(*audio);

  if (moving_head) {
    // A head tracker's output stands in: the procedural head's slow rigid motion.
    const ProceduralHead head{ProceduralHeadOptions{}};
    const int frames = static_cast<int>(std::ceil(performance.timeline.back().end_s * 25.0)) + 1;
    performance.poses.reserve(static_cast<size_t>(frames));
    for (int k = 0; k < frames; ++k)
      performance.poses.push_back(head.HeadPose(static_cast<uint32_t>(k)));
  }
  return performance;
}

Result<std::unique_ptr<VisemeStreamSource>> VisemeStreamSource::Create(
    VisemePerformance performance, const VisemeSourceOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  Result<VisemeLibrary> library =
      DecodeVisemeLibrary(performance.library.data(), performance.library.size());
  if (!library.ok()) return LibraryError(library.status());
  if (performance.timeline.empty()) return InvalidArgument("viseme mode: empty viseme timeline");

  std::unique_ptr<VisemeStreamSource> source(new VisemeStreamSource());
  source->options_ = options;
  // Round to the packets' 1 ms, so that the receiver decodes exactly this timeline.
  for (const TimedViseme& v : performance.timeline) {
    if (!std::isfinite(v.start_s) || !std::isfinite(v.end_s) || v.start_s < 0 ||
        v.end_s < v.start_s || v.end_s * 1000 > static_cast<double>(kMaxTimeMs))
      return InvalidArgument(
          "viseme mode: viseme times must be finite, 0 <= start <= end <= 10^4 s");
    if (static_cast<int>(v.viseme) >= kVisemeCount)
      return InvalidArgument("viseme mode: viseme id outside 0..16");
    TimedViseme rounded{v.viseme, RoundToMs(v.start_s), RoundToMs(v.end_s)};
    if (!source->timeline_.empty() && rounded.start_s < source->timeline_.back().end_s)
      return InvalidArgument("viseme mode: visemes must be sorted and must not overlap");
    source->timeline_.push_back(rounded);
  }
  for (const Pose& p : performance.poses)
    if (!FinitePose(p)) return InvalidArgument("viseme mode: non-finite head pose");
  source->poses_ = std::move(performance.poses);
  source->frame_count_ = std::max(
      1, static_cast<int>(std::ceil(source->timeline_.back().end_s * options.frame_rate - 1e-9)));

  proto::StreamHeader& h = source->header_;
  h.set_format_version(proto::FORMAT_VERSION_CURRENT);
  h.set_units("mm");
  ToProto(library->map, h.mutable_map());
  h.mutable_quantisation()->set_packing(proto::DISPLACEMENT_PACKING_RGB24);
  h.mutable_quantisation()->set_range_mm(library->range_mm);
  h.mutable_frame_rate()->set_num(options.frame_rate);
  h.mutable_frame_rate()->set_den(1);
  h.set_gop_size(static_cast<uint32_t>(options.keyframe_interval));
  h.mutable_mesh()->set_max_edge_mm(options.mesh_max_edge_mm);
  h.set_encoder("facecast 0.1.0 viseme mode");

  // Audio: Opus packets travel with the frame they start in (as in the archive).
  source->audio_of_frame_.resize(static_cast<size_t>(source->frame_count_));
  if (!performance.audio.samples.empty()) {
    proto::AudioTrack track;
    Result<std::vector<AudioPacket>> packets =
        EncodeAudioClip(performance.audio.samples.data(), performance.audio.samples.size(),
                        performance.audio.sample_rate_hz, 1, options.audio, &track);
    if (!packets.ok()) return packets.status().WithContext("audio track");
    std::vector<EncodedFrame> frames(static_cast<size_t>(source->frame_count_));
    for (int k = 0; k < source->frame_count_; ++k) frames[static_cast<size_t>(k)].header.set_pts(k);
    FACECAST_RETURN_IF_ERROR(AttachAudioToFrames(*packets, options.frame_rate, 1, &frames));
    // Remember which packets each frame carries (AttachAudioToFrames keeps their order).
    size_t next = 0;
    for (size_t k = 0; k < frames.size(); ++k)
      for (size_t n = 0; n < frames[k].audio.size(); ++n)
        source->audio_of_frame_[k].push_back(next++);
    source->audio_packets_ = std::move(*packets);
    *h.mutable_audio() = track;
  }
  h.mutable_visemes()->set_library(performance.library.data(), performance.library.size());
  return source;
}

Pose VisemeStreamSource::PoseOf(int index) const {
  if (poses_.empty()) return Pose{};
  return poses_[static_cast<size_t>(
      std::clamp<int>(index, 0, static_cast<int>(poses_.size()) - 1))];
}

Result<proto::FramePacket> VisemeStreamSource::Next(bool force_keyframe) {
  if (done()) return EndOfStream();
  const int f = next_++;
  const double t = static_cast<double>(f) / options_.frame_rate;
  const bool keyframe = force_keyframe || f % options_.keyframe_interval == 0;
  const auto middle_after = [](double time, const TimedViseme& v) { return time < v.Middle(); };
  const auto middle_before = [](const TimedViseme& v, double time) { return v.Middle() < time; };
  // k: the first event whose middle lies after t (V_k of the frame), or the last event.
  const auto after = std::upper_bound(timeline_.begin(), timeline_.end(), t, middle_after);
  const size_t k = after == timeline_.end() ? timeline_.size() - 1
                                            : static_cast<size_t>(after - timeline_.begin());
  size_t first = sent_;
  if (keyframe) {
    // j: the last event whose middle lies before t (strictly, so that a receiver starting
    // here never holds its first event where the whole timeline would blend).
    const auto before = std::lower_bound(timeline_.begin(), timeline_.end(), t, middle_before);
    first = before == timeline_.begin() ? 0 : static_cast<size_t>(before - timeline_.begin()) - 1;
  }
  size_t end = std::max(k + 1, first);
  if (end - first > kMaxEventsPerPacket) {
    deferred_ += static_cast<int64_t>(end - first - kMaxEventsPerPacket);
    end = first + kMaxEventsPerPacket;
  }
  VisemeStreamPacket packet;
  packet.time_ms = std::llround(f * 1000.0 / options_.frame_rate);
  packet.events.assign(timeline_.begin() + static_cast<std::ptrdiff_t>(first),
                       timeline_.begin() + static_cast<std::ptrdiff_t>(end));
  sent_ = std::max(sent_, end);
  packet.pose = PoseOf(f);
  const std::vector<uint8_t> bytes = EncodeVisemePacket(packet, keyframe ? Pose{} : previous_pose_);
  previous_pose_ = packet.pose;

  proto::FramePacket out;
  proto::FrameHeader* header = out.mutable_header();
  header->set_pts(f);
  header->set_frame_index(static_cast<uint32_t>(f));
  header->set_keyframe(keyframe);
  header->set_timestamp_us(std::llround(f * 1e6 / options_.frame_rate));
  const std::vector<size_t>& audio = audio_of_frame_[static_cast<size_t>(f)];
  if (!audio.empty()) header->set_audio_pts(audio_packets_[audio.front()].pts);
  for (size_t n : audio)
    out.add_audio(audio_packets_[n].data.data(), audio_packets_[n].data.size());
  out.set_visemes(bytes.data(), bytes.size());
  return out;
}

// ---------------------------------------------------------------------------------------
// Receiver side.

Status VisemeReceiverOptions::Validate() const {
  if (max_library_bytes < kLibraryFixedHeaderBytes)
    return InvalidArgument("viseme receiver: library cap too small");
  if (max_map_dimension < 8 || max_map_dimension > VisemeLibraryLimits::kMaxDimension ||
      max_texture_dimension < 8 || max_texture_dimension > VisemeLibraryLimits::kMaxDimension)
    return InvalidArgument("viseme receiver: map and texture caps must be in 8..1024");
  return Status::Ok();
}

Result<std::unique_ptr<VisemeReceiver>> VisemeReceiver::Create(
    const proto::StreamHeader& header, const VisemeReceiverOptions& options) {
  FACECAST_RETURN_IF_ERROR(options.Validate());
  if (!IsVisemeModeHeader(header)) return InvalidArgument("not a viseme-mode stream header");
  if (header.has_displacement() || header.has_texture() || header.has_mask())
    return InvalidData("a viseme-mode stream header carries no video tracks");
  FACECAST_RETURN_IF_ERROR(ValidateStreamHeaderCommon(header, 1, 240, "viseme receiver"));
  Result<MapGeometry> map = FromProto(header.map());
  if (!map.ok()) return map.status().WithContext("stream header map");

  // The library, with its sizes checked before anything is inflated.
  const std::string& bytes = header.visemes().library();
  if (bytes.size() > options.max_library_bytes)
    return ResourceExhausted("viseme library: " + std::to_string(bytes.size()) +
                             " bytes, more than this receiver accepts (" +
                             std::to_string(options.max_library_bytes) + ")");
  const auto* data = reinterpret_cast<const uint8_t*>(bytes.data());
  if (bytes.size() < kLibraryFixedHeaderBytes)
    return InvalidData("viseme library: truncated header");
  if (std::memcmp(data, "FCVL", 4) != 0)
    return InvalidData("viseme library: not a viseme library (bad magic)");
  const uint32_t map_w = ReadU32Le(data + kLibraryMapSizeOffset);
  const uint32_t map_h = ReadU32Le(data + kLibraryMapSizeOffset + 4);
  const uint32_t tex_w = ReadU32Le(data + kLibraryTextureSizeOffset);
  const uint32_t tex_h = ReadU32Le(data + kLibraryTextureSizeOffset + 4);
  if (map_w > static_cast<uint32_t>(options.max_map_dimension) ||
      map_h > static_cast<uint32_t>(options.max_map_dimension) ||
      tex_w > static_cast<uint32_t>(options.max_texture_dimension) ||
      tex_h > static_cast<uint32_t>(options.max_texture_dimension))
    return ResourceExhausted("viseme library: map " + std::to_string(map_w) + "x" +
                             std::to_string(map_h) + " / texture " + std::to_string(tex_w) + "x" +
                             std::to_string(tex_h) + " exceeds this receiver's limits (" +
                             std::to_string(options.max_map_dimension) + " / " +
                             std::to_string(options.max_texture_dimension) + ")");
  Result<VisemeLibrary> library = DecodeVisemeLibrary(data, bytes.size());
  if (!library.ok()) return LibraryError(library.status());
  if (!SameMap(library->map, *map))
    return InvalidData("viseme library: its map geometry differs from the stream header's");
  if (library->range_mm != header.quantisation().range_mm())
    return InvalidData("viseme library: its displacement range differs from the stream header's");

  std::unique_ptr<VisemeReceiver> receiver(new VisemeReceiver());
  receiver->header_ = header;
  receiver->frame_rate_ = static_cast<double>(header.frame_rate().num()) /
                          static_cast<double>(header.frame_rate().den());
  SynthesisOptions synthesis;
  synthesis.frame_rate = receiver->frame_rate_;
  synthesis.mode = options.blend;
  Result<VisemeSynthesiser> synthesiser = VisemeSynthesiser::Create(std::move(*library), synthesis);
  if (!synthesiser.ok()) return LibraryError(synthesiser.status());
  receiver->synthesiser_ = std::make_unique<VisemeSynthesiser>(std::move(*synthesiser));
  return receiver;
}

Status VisemeReceiver::Merge(const std::vector<TimedViseme>& events, bool keyframe) {
  // Check first, so that a bad packet leaves the timeline as it was.
  for (size_t n = 0; n < events.size(); ++n) {
    if (events[n].end_s < events[n].start_s)
      return InvalidData("viseme packet: event ends before it starts");
    if (n > 0 && events[n].start_s < events[n - 1].end_s)
      return InvalidData("viseme packet: events overlap or go back in time");
  }
  if (events.empty()) return Status::Ok();
  if (keyframe) {
    // A keyframe repeats the events around its time: they replace what is held from there on.
    while (!timeline_.empty() && timeline_.back().start_s >= events.front().start_s)
      timeline_.pop_back();
  }
  if (!timeline_.empty() && events.front().start_s < timeline_.back().end_s)
    return InvalidData("viseme packet: events overlap the ones received before");
  timeline_.insert(timeline_.end(), events.begin(), events.end());
  if (timeline_.size() > kMaxHeldEvents)
    timeline_.erase(timeline_.begin(),
                    timeline_.begin() + static_cast<std::ptrdiff_t>(kMaxHeldEvents / 2));
  return Status::Ok();
}

Status VisemeReceiver::Accept(const proto::FramePacket& packet, VisemeFrameInfo* info) {
  const proto::FrameHeader& h = packet.header();
  const int64_t index = h.frame_index();
  const bool continuous = last_index_ >= 0 && index == last_index_ + 1;
  last_index_ = index;
  if (!h.keyframe() && (waiting_keyframe_ || !continuous)) {
    waiting_keyframe_ = true;
    ++skipped_;
    return Status(StatusCode::kNeedMoreInput, "waiting for a keyframe");
  }
  auto bad = [&](Status s) {
    waiting_keyframe_ = true;
    ++bad_;
    return s;
  };
  // pts / frame rate is the synthesis time; the packet format caps times at 10^7 ms.
  if (h.pts() < 0 ||
      static_cast<double>(h.pts()) / frame_rate_ * 1000 > static_cast<double>(kMaxTimeMs))
    return bad(InvalidData("viseme frame: pts outside the stream's time range"));
  if (packet.visemes().empty()) return bad(InvalidData("viseme frame: no viseme packet"));
  const Pose previous = h.keyframe() ? Pose{} : previous_pose_;
  Result<VisemeStreamPacket> decoded = DecodeVisemePacket(
      reinterpret_cast<const uint8_t*>(packet.visemes().data()), packet.visemes().size(), previous);
  if (!decoded.ok()) return bad(decoded.status());
  if (!FinitePose(decoded->pose)) return bad(InvalidData("viseme packet: bad pose"));
  if (Status s = Merge(decoded->events, h.keyframe()); !s.ok()) return bad(s);
  previous_pose_ = decoded->pose;
  waiting_keyframe_ = false;
  ++accepted_;
  if (info) {
    info->pts = h.pts();
    info->index = h.frame_index();
    info->keyframe = h.keyframe();
    info->pose = decoded->pose;
    info->audio.clear();
    const int64_t step = header_.audio().frame_samples();
    for (int k = 0; k < packet.audio_size(); ++k) {
      const std::string& a = packet.audio(k);
      info->audio.push_back(
          AudioPacket{std::vector<uint8_t>(a.begin(), a.end()), h.audio_pts() + k * step});
    }
  }
  return Status::Ok();
}

Result<EllipsoidFrame> VisemeReceiver::Synthesise(const VisemeFrameInfo& info) {
  const Ellipsoid ellipsoid = synthesiser_->library().ellipsoid.Transformed(info.pose.ToIsometry());
  return synthesiser_->Frame(timeline_, static_cast<uint32_t>(info.pts), ellipsoid, info.pose);
}

}  // namespace facecast::client
