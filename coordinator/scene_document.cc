#include "coordinator/scene_document.h"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"

namespace treeray {
namespace {

constexpr int64_t kGone = INT64_MIN;  // a name whose object was removed

// Reads a JSON file once, byte by byte, keeping the offsets of the top
// level's members and of each element of its "objects" array. The file
// was checked by the scene loader when it was loaded: this only finds
// where things are, and fails (never loops) on what it does not expect.
class Scanner {
 public:
  explicit Scanner(std::streambuf* in) : in_(in) {}
  uint64_t pos() const { return pos_; }
  int Peek() { return in_->sgetc(); }
  int Get(std::string* keep = nullptr) {
    const int c = in_->sbumpc();
    if (c == std::char_traits<char>::eof()) return c;
    ++pos_;
    if (keep) keep->push_back(static_cast<char>(c));
    return c;
  }
  void Space(std::string* keep = nullptr) {
    for (int c = Peek(); c == ' ' || c == '\n' || c == '\r' || c == '\t'; c = Peek()) Get(keep);
  }
  absl::Status Expect(char want, std::string* keep = nullptr) {
    Space(keep);
    if (Get(keep) != want) return Error(absl::StrCat("expected '", std::string(1, want), "'"));
    return absl::OkStatus();
  }
  // A string token, its bytes (with the quotes) added to `keep`.
  absl::Status String(std::string* keep) {
    if (Get(keep) != '"') return Error("expected a string");
    for (;;) {
      const int c = Get(keep);
      if (c == std::char_traits<char>::eof()) return Error("the file ends in a string");
      if (c == '"') return absl::OkStatus();
      if (c == '\\' && Get(keep) == std::char_traits<char>::eof())
        return Error("the file ends in a string");
    }
  }
  // Any value, its bytes added to `keep` when given.
  absl::Status Value(std::string* keep = nullptr) {
    constexpr int kEof = std::char_traits<char>::eof();
    Space();
    int c = Peek();
    if (c == '"') return String(keep);
    if (c == '{' || c == '[') {
      for (int depth = 0;;) {
        c = Peek();
        if (c == kEof) return Error("the file ends in a value");
        if (c == '"') {
          if (absl::Status st = String(keep); !st.ok()) return st;
          continue;
        }
        Get(keep);
        if (c == '{' || c == '[')
          ++depth;
        else if ((c == '}' || c == ']') && --depth == 0)
          return absl::OkStatus();
      }
    }
    bool any = false;
    for (c = Peek(); c != kEof && c != ',' && c != '}' && c != ']' && c != ' ' && c != '\n' &&
                     c != '\r' && c != '\t';
         c = Peek()) {
      Get(keep);
      any = true;
    }
    return any ? absl::OkStatus() : Error("expected a value");
  }
  absl::Status Error(const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat("scene file at byte ", pos_, ": ", what));
  }

 private:
  std::streambuf* in_;
  uint64_t pos_ = 0;
};

std::string Decode(const std::string& token) {
  nlohmann::json j = nlohmann::json::parse(token, nullptr, /*allow_exceptions=*/false);
  return j.is_string() ? j.get<std::string>() : std::string();
}

// A key token's text: as it is when it has no escape (every key the scan
// looks for), else decoded.
std::string Key(const std::string& token) {
  if (token.find('\\') == std::string::npos && token.size() >= 2)
    return token.substr(1, token.size() - 2);
  return Decode(token);
}

}  // namespace

absl::StatusOr<std::shared_ptr<const SceneDocument>> SceneDocument::Index(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return absl::InternalError(absl::StrCat("scene document: cannot read ", path));
  auto base = std::make_shared<Base>();
  base->path = path;
  auto names = std::make_shared<absl::flat_hash_map<std::string, Entry>>();
  auto doc = std::shared_ptr<SceneDocument>(new SceneDocument());
  Scanner s(file.rdbuf());
  if (absl::Status st = s.Expect('{'); !st.ok()) return st;
  for (;;) {
    s.Space();
    if (s.Peek() == '}') break;
    std::string key;
    if (absl::Status st = s.String(&key); !st.ok()) return st;
    if (absl::Status st = s.Expect(':'); !st.ok()) return st;
    s.Space();
    if (Key(key) == "objects" && s.Peek() == '[') {
      s.Get();
      for (;;) {
        s.Space();
        if (s.Peek() == ']') {
          s.Get();
          break;
        }
        const uint64_t begin = s.pos();
        std::string name;
        if (s.Peek() == '{') {
          // An object: its own keys, for its name.
          s.Get();
          for (;;) {
            s.Space();
            if (s.Peek() == '}') {
              s.Get();
              break;
            }
            std::string k;
            if (absl::Status st = s.String(&k); !st.ok()) return st;
            if (absl::Status st = s.Expect(':'); !st.ok()) return st;
            s.Space();
            if (Key(k) == "name" && s.Peek() == '"') {
              std::string v;
              if (absl::Status st = s.String(&v); !st.ok()) return st;
              name = Decode(v);
            } else if (absl::Status st = s.Value(); !st.ok()) {
              return st;
            }
            s.Space();
            if (s.Peek() == ',') s.Get();
          }
        } else if (absl::Status st = s.Value(); !st.ok()) {
          return st;
        }
        const Entry e = static_cast<Entry>(base->begin.size());
        base->begin.push_back(begin);
        base->end.push_back(s.pos());
        if (!name.empty()) names->emplace(name, e);
        s.Space();
        if (s.Peek() == ',') s.Get();
      }
    } else {
      std::string value;
      if (absl::Status st = s.Value(&value); !st.ok()) return st;
      if (!doc->settings_.empty()) doc->settings_ += ",";
      doc->settings_ += key + ":" + value;
    }
    s.Space();
    if (s.Peek() == ',')
      s.Get();
    else if (s.Peek() != '}')
      return s.Error("expected ',' or '}'");
  }
  auto order = std::make_shared<std::vector<Entry>>(base->begin.size());
  for (size_t i = 0; i < order->size(); ++i) (*order)[i] = static_cast<Entry>(i);
  doc->order_ = std::move(order);
  doc->base_ = std::move(base);
  doc->names_ = std::move(names);
  doc->replaced_ = std::make_shared<absl::flat_hash_map<Entry, std::string>>();
  return std::shared_ptr<const SceneDocument>(std::move(doc));
}

std::optional<size_t> SceneDocument::Find(const std::string& name) const {
  Entry e;
  if (auto d = name_delta_.find(name); d != name_delta_.end()) {
    if (d->second == kGone) return std::nullopt;
    e = d->second;
  } else if (auto b = names_->find(name); b != names_->end()) {
    e = b->second;
  } else {
    return std::nullopt;
  }
  // Base entries come first, ascending; brought ones after, in arrival
  // order (-1, -2, ...).
  const std::vector<Entry>& order = *order_;
  const auto split =
      std::partition_point(order.begin(), order.end(), [](Entry x) { return x >= 0; });
  auto it = e >= 0 ? std::lower_bound(order.begin(), split, e)
                   : std::lower_bound(split, order.end(), e, std::greater<Entry>());
  if (it == order.end() || *it != e) return std::nullopt;
  return static_cast<size_t>(it - order.begin());
}

absl::StatusOr<std::string> SceneDocument::Text(Entry e) const {
  if (auto r = replaced_->find(e); r != replaced_->end()) return r->second;
  if (e < 0) return absl::InternalError("scene document: an object without its text");
  std::ifstream in(base_->path, std::ios::binary);
  const uint64_t b = base_->begin[e], n = base_->end[e] - b;
  std::string out(n, '\0');
  in.seekg(static_cast<std::streamoff>(b));
  in.read(out.data(), static_cast<std::streamsize>(n));
  if (!in) return absl::InternalError(absl::StrCat("scene document: cannot read ", base_->path));
  return out;
}

absl::StatusOr<std::string> SceneDocument::Excerpt(const std::vector<size_t>& indexes) const {
  std::string out = "{" + settings_ + (settings_.empty() ? "" : ",") + "\"objects\":[";
  for (size_t i = 0; i < indexes.size(); ++i) {
    if (indexes[i] >= order_->size()) return absl::InternalError("scene document: no such object");
    auto t = Text((*order_)[indexes[i]]);
    if (!t.ok()) return t.status();
    if (i > 0) out += ",";
    out += *t;
  }
  return out + "]}";
}

absl::Status SceneDocument::Write(std::ostream& out) const {
  std::ifstream in(base_->path, std::ios::binary);
  if (!in) return absl::InternalError(absl::StrCat("scene document: cannot read ", base_->path));
  out << "{" << settings_ << (settings_.empty() ? "" : ",") << "\"objects\":[\n";
  std::string buf;
  const std::vector<Entry>& order = *order_;
  for (size_t i = 0; i < order.size();) {
    if (i > 0) out << ",\n";
    const Entry e = order[i];
    if (e < 0 || replaced_->contains(e)) {
      auto t = Text(e);
      if (!t.ok()) return t.status();
      out << *t;
      ++i;
      continue;
    }
    // A run of base objects that follow each other in the file is copied
    // as one range, separators and all.
    size_t j = i + 1;
    while (j < order.size() && order[j] == order[j - 1] + 1 && !replaced_->contains(order[j])) ++j;
    const uint64_t b = base_->begin[e], n = base_->end[order[j - 1]] - b;
    in.seekg(static_cast<std::streamoff>(b));
    for (uint64_t left = n; left > 0;) {
      buf.resize(std::min<uint64_t>(left, 1 << 20));
      in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
      if (!in)
        return absl::InternalError(absl::StrCat("scene document: cannot read ", base_->path));
      out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
      left -= buf.size();
    }
    i = j;
  }
  out << "]}\n";
  return out ? absl::OkStatus()
             : absl::InternalError("scene document: cannot write the edited scene");
}

std::shared_ptr<const SceneDocument> SceneDocument::Edited(const std::vector<size_t>& indexes,
                                                           const ExcerptEdit& edit) const {
  auto next = std::shared_ptr<SceneDocument>(new SceneDocument(*this));
  next->settings_ = edit.settings;
  auto replaced = std::make_shared<absl::flat_hash_map<Entry, std::string>>(*replaced_);
  std::vector<char> kept(indexes.size(), 0);
  std::vector<Entry> appended;
  for (size_t k = 0; k < edit.origin.size(); ++k) {
    if (edit.origin[k] >= 0) {
      kept[edit.origin[k]] = 1;
      if (!edit.text[k].empty()) (*replaced)[(*order_)[indexes[edit.origin[k]]]] = edit.text[k];
      continue;
    }
    const Entry e = --next->brought_;
    (*replaced)[e] = edit.text[k];
    if (!edit.names[k].empty()) next->name_delta_[edit.names[k]] = e;
    appended.push_back(e);
  }
  absl::flat_hash_set<Entry> gone;
  for (size_t j = 0; j < indexes.size(); ++j) {
    if (kept[j]) continue;
    const Entry e = (*order_)[indexes[j]];
    gone.insert(e);
    replaced->erase(e);
    if (!edit.excerpt_names[j].empty() && !next->name_delta_.contains(edit.excerpt_names[j]))
      next->name_delta_[edit.excerpt_names[j]] = kGone;
    else if (!edit.excerpt_names[j].empty() && next->name_delta_[edit.excerpt_names[j]] == e)
      next->name_delta_[edit.excerpt_names[j]] = kGone;
  }
  if (!gone.empty() || !appended.empty()) {
    auto order = std::make_shared<std::vector<Entry>>(*order_);
    if (!gone.empty()) std::erase_if(*order, [&gone](Entry e) { return gone.contains(e); });
    order->insert(order->end(), appended.begin(), appended.end());
    next->order_ = std::move(order);
  }
  next->replaced_ = std::move(replaced);
  return next;
}

}  // namespace treeray
