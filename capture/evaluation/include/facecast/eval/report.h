// The result of an evaluation (facecast::eval): its figures in order, each with its unit, the
// thesis's figure or the target it is held to, and whether it met that target; one printer for
// people (aligned text) and one for programs (JSON, one key per figure).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace facecast::eval {

/// Whether a figure met the target it is compared with.
enum class Verdict { kNone, kPass, kFail };

/// One measured figure.
struct Figure {
  std::string key;        ///< JSON key, snake_case with its unit, e.g. "surface_rms_mm"
  double value = 0;       ///< NaN when it could not be measured (JSON null)
  std::string unit;       ///< printed after the value, e.g. "mm", "dB", "kbit/s"
  std::string label;      ///< what it is, for the text form
  std::string reference;  ///< the thesis's figure or the target, e.g. "<= 0.5 mm"
  Verdict verdict = Verdict::kNone;
};

/// An evaluation's figures in the order they were added. Keys are unique: adding a key again
/// replaces the earlier figure in place.
class Report {
 public:
  explicit Report(std::string name) : name_(std::move(name)) {}

  Report& Add(Figure figure);
  /// Add({key, value, unit, label, reference, verdict}).
  Report& Add(const std::string& key, double value, const std::string& unit,
              const std::string& label, const std::string& reference = "",
              Verdict verdict = Verdict::kNone);
  /// A figure held to an upper bound: verdict kPass when value <= bound (NaN fails).
  Report& AddAtMost(const std::string& key, double value, double bound, const std::string& unit,
                    const std::string& label);
  /// A figure held to a lower bound: verdict kPass when value >= bound (NaN fails).
  Report& AddAtLeast(const std::string& key, double value, double bound, const std::string& unit,
                     const std::string& label);
  /// A free-text note printed under the figures (JSON: the "notes" array).
  Report& Note(std::string text);

  const std::string& name() const { return name_; }
  const std::vector<Figure>& figures() const { return figures_; }
  const std::vector<std::string>& notes() const { return notes_; }
  /// The figure with `key`, or nullptr.
  const Figure* Find(const std::string& key) const;
  /// Its value; NaN when there is no such figure.
  double Value(const std::string& key) const;
  /// True when no figure has verdict kFail.
  bool AllPassed() const;

  /// "name:" then one aligned line per figure (label, value, unit, reference, PASS/FAIL),
  /// then the notes; ends with a newline.
  std::string Text() const;
  /// {"evaluation": name, key: value, ..., "targets_met": bool, "notes": [...]}; NaN and
  /// infinities as null; one line, no trailing newline.
  std::string Json() const;

 private:
  std::string name_;
  std::vector<Figure> figures_;
  std::vector<std::string> notes_;
};

/// `text` as a JSON string literal (quotes, backslashes and control characters escaped).
std::string JsonString(const std::string& text);
/// `value` as a JSON number (shortest round-trip form up to 10 significant digits) or null.
std::string JsonNumber(double value);

}  // namespace facecast::eval
