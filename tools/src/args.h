// Minimal command-line parsing for the facecast tools: --flag VALUE, --switch, positionals,
// and a generated --help.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "facecast/model/status.h"

namespace facecast::tools {

struct FlagSpec {
  std::string name;        ///< without dashes, e.g. "out"
  std::string value_name;  ///< e.g. "DIR"; empty for a boolean switch
  std::string help;
  std::string default_value;
};

class Args {
 public:
  Args(std::string command, std::string usage, std::string description,
       std::vector<FlagSpec> flags);

  /// Parses argv[1..] (argv[0] is the subcommand). Returns false with a message in error()
  /// on bad input; help_requested() when --help or -h was given.
  bool Parse(int argc, char** argv);
  bool help_requested() const { return help_; }
  const std::string& error() const { return error_; }
  /// The --help text: generated from the usage, description and flags, or set_help's.
  std::string Help() const;
  /// Replaces the generated --help text (for commands whose help is laid out by hand).
  void set_help(std::string text) { help_text_ = std::move(text); }
  const std::string& command() const { return command_; }

  bool Has(const std::string& name) const;
  std::string Get(const std::string& name) const;  ///< value or default
  Result<int> GetInt(const std::string& name, int min, int max) const;
  Result<double> GetDouble(const std::string& name, double min, double max) const;
  /// When the flag was given, its value (checked as GetInt/GetDouble) into `*field`; left as
  /// it is otherwise (an options struct's default or profile value stays).
  Status SetIfGiven(const std::string& name, int min, int max, int* field) const;
  Status SetIfGiven(const std::string& name, double min, double max, double* field) const;
  const std::vector<std::string>& positionals() const { return positionals_; }

 private:
  const FlagSpec* Find(const std::string& name) const;
  std::string command_, usage_, description_, help_text_;
  std::vector<FlagSpec> flags_;
  std::map<std::string, std::string> values_;
  std::vector<std::string> positionals_;
  bool help_ = false;
  std::string error_;
};

/// Parses and handles --help / errors: returns 0 to continue, or the exit code to return
/// (0 after printing help, 2 after a usage error).
int ParseOrExit(Args* args, int argc, char** argv, bool* done);

/// Reports a failed status on stderr as "facecast <command>: error: <message>"; returns 1.
int Fail(const std::string& command, const Status& status);

/// A tiny JSON object writer (keys in insertion order, numbers with 6 significant digits).
class JsonObject {
 public:
  JsonObject& Add(const std::string& key, double value);
  JsonObject& Add(const std::string& key, int64_t value);
  JsonObject& Add(const std::string& key, int value) {
    return Add(key, static_cast<int64_t>(value));
  }
  JsonObject& Add(const std::string& key, const std::string& value);
  JsonObject& Add(const std::string& key, const char* value) {
    return Add(key, std::string(value));
  }
  JsonObject& Add(const std::string& key, bool value);
  JsonObject& AddRaw(const std::string& key, const std::string& json);
  std::string str() const { return "{" + body_ + "}"; }

 private:
  void Key(const std::string& key);
  std::string body_;
};
std::string JsonArray(const std::vector<std::string>& items);
std::string JsonEscape(const std::string& text);

/// A progress line "label: n/total frames, x fps, ETA s" on stderr when it is a terminal.
class Progress {
 public:
  Progress(std::string label, int total);
  void Update(int done);
  void Finish();

 private:
  std::string label_;
  int total_;
  double start_;
  double last_ = 0;
  bool tty_;
};

double NowSeconds();
/// CPU time of this process (all its threads): benchmark figures use it, so that other
/// processes on the machine do not distort the throughput figures.
double ThreadCpuSeconds();

}  // namespace facecast::tools
