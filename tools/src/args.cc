#include "args.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <sstream>

namespace facecast::tools {

Args::Args(std::string command, std::string usage, std::string description,
           std::vector<FlagSpec> flags)
    : command_(std::move(command)),
      usage_(std::move(usage)),
      description_(std::move(description)),
      flags_(std::move(flags)) {}

const FlagSpec* Args::Find(const std::string& name) const {
  for (const FlagSpec& f : flags_)
    if (f.name == name) return &f;
  return nullptr;
}

bool Args::Parse(int argc, char** argv) {
  for (int k = 1; k < argc; ++k) {
    std::string arg = argv[k];
    if (arg == "--help" || arg == "-h") {
      help_ = true;
      return true;
    }
    if (arg.rfind("--", 0) == 0 && arg.size() > 2) {
      std::string name = arg.substr(2), value;
      const size_t eq = name.find('=');
      bool inline_value = eq != std::string::npos;
      if (inline_value) {
        value = name.substr(eq + 1);
        name = name.substr(0, eq);
      }
      const FlagSpec* spec = Find(name);
      if (!spec) {
        error_ = "unknown option --" + name;
        return false;
      }
      if (spec->value_name.empty()) {
        if (inline_value) {
          error_ = "option --" + name + " takes no value";
          return false;
        }
        values_[name] = "1";
        continue;
      }
      if (!inline_value) {
        if (k + 1 >= argc) {
          error_ = "option --" + name + " needs a value (" + spec->value_name + ")";
          return false;
        }
        value = argv[++k];
      }
      values_[name] = value;
      continue;
    }
    if (arg == "-o") {  // common alias for --out / --output
      const char* alias = Find("output") ? "output" : "out";
      if (!Find(alias) || k + 1 >= argc) {
        error_ = "-o needs a value";
        return false;
      }
      values_[alias] = argv[++k];
      continue;
    }
    positionals_.push_back(arg);
  }
  return true;
}

std::string Args::Help() const {
  if (!help_text_.empty()) return help_text_;
  std::ostringstream out;
  out << "usage: facecast " << command_ << " " << usage_ << "\n\n" << description_ << "\n";
  if (!flags_.empty()) out << "\noptions:\n";
  for (const FlagSpec& f : flags_) {
    std::string left = "  --" + f.name + (f.value_name.empty() ? "" : " " + f.value_name);
    if (left.size() < 26)
      left.resize(26, ' ');
    else
      left += "\n" + std::string(26, ' ');
    out << left << f.help;
    if (!f.default_value.empty()) out << " (default: " << f.default_value << ")";
    out << "\n";
  }
  out << "  --help                  show this help\n";
  return out.str();
}

bool Args::Has(const std::string& name) const { return values_.count(name) > 0; }

std::string Args::Get(const std::string& name) const {
  auto it = values_.find(name);
  if (it != values_.end()) return it->second;
  const FlagSpec* spec = Find(name);
  return spec ? spec->default_value : "";
}

Result<int> Args::GetInt(const std::string& name, int min, int max) const {
  const std::string text = Get(name);
  char* end = nullptr;
  const long value = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || value < min || value > max)
    return InvalidArgument("--" + name + " must be an integer in " + std::to_string(min) + ".." +
                           std::to_string(max) + ", got '" + text + "'");
  return static_cast<int>(value);
}

Status Args::SetIfGiven(const std::string& name, int min, int max, int* field) const {
  if (!Has(name)) return Status::Ok();
  Result<int> value = GetInt(name, min, max);
  if (!value.ok()) return value.status();
  *field = *value;
  return Status::Ok();
}

Status Args::SetIfGiven(const std::string& name, double min, double max, double* field) const {
  if (!Has(name)) return Status::Ok();
  Result<double> value = GetDouble(name, min, max);
  if (!value.ok()) return value.status();
  *field = *value;
  return Status::Ok();
}

Result<double> Args::GetDouble(const std::string& name, double min, double max) const {
  const std::string text = Get(name);
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !(value >= min && value <= max))
    return InvalidArgument("--" + name + " must be a number in [" + std::to_string(min) + ", " +
                           std::to_string(max) + "], got '" + text + "'");
  return value;
}

int ParseOrExit(Args* args, int argc, char** argv, bool* done) {
  *done = true;
  if (!args->Parse(argc, argv)) {
    std::cerr << "facecast: " << args->error() << "\n\n" << args->Help();
    return 2;
  }
  if (args->help_requested()) {
    std::cout << args->Help();
    return 0;
  }
  *done = false;
  return 0;
}

int Fail(const std::string& command, const Status& status) {
  std::cerr << "facecast " << command << ": error: " << status.message() << "\n";
  return 1;
}

void JsonObject::Key(const std::string& key) {
  if (!body_.empty()) body_ += ", ";
  body_ += "\"" + JsonEscape(key) + "\": ";
}
JsonObject& JsonObject::Add(const std::string& key, double value) {
  Key(key);
  if (!std::isfinite(value)) {
    body_ += "null";
  } else {
    char buffer[32];
    std::snprintf(buffer, sizeof(buffer), "%.6g", value);
    body_ += buffer;
  }
  return *this;
}
JsonObject& JsonObject::Add(const std::string& key, int64_t value) {
  Key(key);
  body_ += std::to_string(value);
  return *this;
}
JsonObject& JsonObject::Add(const std::string& key, const std::string& value) {
  Key(key);
  body_ += "\"" + JsonEscape(value) + "\"";
  return *this;
}
JsonObject& JsonObject::Add(const std::string& key, bool value) {
  Key(key);
  body_ += value ? "true" : "false";
  return *this;
}
JsonObject& JsonObject::AddRaw(const std::string& key, const std::string& json) {
  Key(key);
  body_ += json;
  return *this;
}

std::string JsonArray(const std::vector<std::string>& items) {
  std::string out = "[";
  for (size_t k = 0; k < items.size(); ++k) out += (k ? ", " : "") + items[k];
  return out + "]";
}

std::string JsonEscape(const std::string& text) {
  std::string out;
  for (char ch : text) {
    switch (ch) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(ch) < 0x20) {
          char buffer[8];
          std::snprintf(buffer, sizeof(buffer), "\\u%04x", ch);
          out += buffer;
        } else {
          out += ch;
        }
    }
  }
  return out;
}

double NowSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double ThreadCpuSeconds() {
  timespec now{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &now);
  return now.tv_sec + now.tv_nsec * 1e-9;
}

Progress::Progress(std::string label, int total)
    : label_(std::move(label)), total_(total), start_(NowSeconds()), tty_(isatty(2) != 0) {}

void Progress::Update(int done) {
  if (!tty_) return;
  const double now = NowSeconds();
  if (now - last_ < 0.2 && done < total_) return;
  last_ = now;
  const double fps = done / std::max(now - start_, 1e-9);
  const double eta = fps > 0 ? (total_ - done) / fps : 0;
  std::fprintf(stderr, "\r%s: %d/%d frames, %.1f fps, ETA %.0f s   ", label_.c_str(), done, total_,
               fps, eta);
}

void Progress::Finish() {
  if (tty_) std::fprintf(stderr, "\n");
}

}  // namespace facecast::tools
