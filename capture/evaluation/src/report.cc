#include "facecast/eval/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace facecast::eval {

Report& Report::Add(Figure figure) {
  for (Figure& existing : figures_)
    if (existing.key == figure.key) {
      existing = std::move(figure);
      return *this;
    }
  figures_.push_back(std::move(figure));
  return *this;
}

Report& Report::Add(const std::string& key, double value, const std::string& unit,
                    const std::string& label, const std::string& reference, Verdict verdict) {
  return Add(Figure{key, value, unit, label, reference, verdict});
}

namespace {
// A bound as printed beside a figure: four significant digits.
std::string BoundText(const char* relation, double bound, const std::string& unit) {
  char text[32];
  std::snprintf(text, sizeof text, "%.4g", bound);
  return std::string(relation) + " " + text + (unit.empty() ? "" : " " + unit);
}
}  // namespace

Report& Report::AddAtMost(const std::string& key, double value, double bound,
                          const std::string& unit, const std::string& label) {
  return Add(key, value, unit, label, BoundText("<=", bound, unit),
             value <= bound ? Verdict::kPass : Verdict::kFail);
}

Report& Report::AddAtLeast(const std::string& key, double value, double bound,
                           const std::string& unit, const std::string& label) {
  return Add(key, value, unit, label, BoundText(">=", bound, unit),
             value >= bound ? Verdict::kPass : Verdict::kFail);
}

Report& Report::Note(std::string text) {
  notes_.push_back(std::move(text));
  return *this;
}

const Figure* Report::Find(const std::string& key) const {
  for (const Figure& f : figures_)
    if (f.key == key) return &f;
  return nullptr;
}

double Report::Value(const std::string& key) const {
  const Figure* f = Find(key);
  return f ? f->value : std::nan("");
}

bool Report::AllPassed() const {
  return std::none_of(figures_.begin(), figures_.end(),
                      [](const Figure& f) { return f.verdict == Verdict::kFail; });
}

std::string Report::Text() const {
  size_t width = 0;
  for (const Figure& f : figures_)
    width = std::max(width, (f.label.empty() ? f.key : f.label).size());
  std::string out = name_ + ":\n";
  char buffer[64];
  for (const Figure& f : figures_) {
    const std::string label = f.label.empty() ? f.key : f.label;
    out += "  " + label + std::string(width - label.size() + 2, ' ');
    if (std::isfinite(f.value)) {
      const double magnitude = std::abs(f.value);
      std::snprintf(buffer, sizeof buffer,
                    magnitude != 0 && magnitude < 0.01 ? "%.5f"
                    : magnitude < 100                  ? "%.3f"
                                                       : "%.1f",
                    f.value);
      out += buffer;
    } else {
      out += "n/a";
    }
    if (!f.unit.empty()) out += " " + f.unit;
    if (!f.reference.empty()) out += "   (" + f.reference + ")";
    if (f.verdict == Verdict::kPass) out += "  PASS";
    if (f.verdict == Verdict::kFail) out += "  FAIL";
    out += "\n";
  }
  for (const std::string& note : notes_) out += "  note: " + note + "\n";
  return out;
}

std::string Report::Json() const {
  std::string out = "{\"evaluation\":" + JsonString(name_);
  for (const Figure& f : figures_) out += "," + JsonString(f.key) + ":" + JsonNumber(f.value);
  out += std::string(",\"targets_met\":") + (AllPassed() ? "true" : "false");
  out += ",\"notes\":[";
  for (size_t k = 0; k < notes_.size(); ++k) out += (k ? "," : "") + JsonString(notes_[k]);
  return out + "]}";
}

std::string JsonString(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20) {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\u%04x", u);
      out += buffer;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string JsonNumber(double value) {
  if (!std::isfinite(value)) return "null";
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.10g", value);
  return buffer;
}

}  // namespace facecast::eval
