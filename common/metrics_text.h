// Prometheus' text exposition format (version 0.0.4), written family by
// family: each metric's HELP and TYPE once, then its samples, which must
// follow one another. Label values are escaped as the format asks.
#pragma once

#include <cmath>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace treeray {

class MetricsText {
 public:
  using Labels = std::vector<std::pair<std::string, std::string>>;
  static constexpr const char* kContentType = "text/plain; version=0.0.4; charset=utf-8";

  // `type`: "counter" or "gauge". A name already begun only adds a sample.
  void Add(const std::string& name, const char* type, const char* help, double value,
           const Labels& labels = {}) {
    if (name != family_) {
      absl::StrAppend(&text_, "# HELP ", name, " ", help, "\n# TYPE ", name, " ", type, "\n");
      family_ = name;
    }
    absl::StrAppend(&text_, name);
    if (!labels.empty()) {
      text_ += '{';
      for (size_t i = 0; i < labels.size(); ++i) {
        if (i > 0) text_ += ',';
        absl::StrAppend(&text_, labels[i].first, "=\"", Escape(labels[i].second), "\"");
      }
      text_ += '}';
    }
    text_ += ' ';
    if (std::isnan(value))
      text_ += "NaN";
    else if (std::isinf(value))
      text_ += value > 0 ? "+Inf" : "-Inf";
    else
      absl::StrAppend(&text_, Number(value));
    text_ += '\n';
  }
  const std::string& text() const { return text_; }

 private:
  // The shortest of 15 or 17 digits that reads back as `value`.
  static std::string Number(double value) {
    std::string s = absl::StrFormat("%.15g", value);
    if (std::strtod(s.c_str(), nullptr) != value) s = absl::StrFormat("%.17g", value);
    return s;
  }
  static std::string Escape(const std::string& v) {
    std::string out;
    for (char c : v) {
      if (c == '\\')
        out += "\\\\";
      else if (c == '"')
        out += "\\\"";
      else if (c == '\n')
        out += "\\n";
      else
        out += c;
    }
    return out;
  }
  std::string text_;
  std::string family_;
};

}  // namespace treeray
