// A scene file as the coordinator keeps it for edits: the file it came
// from, an index of its objects (byte ranges and names, made by one scan),
// and the edits so far as objects removed, replaced and appended over it.
// An edit reads and parses only the objects it names, so that its cost
// follows what it touches, not the scene's size; the whole edited file is
// written only when a placement needs it (a refilled node, say).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"

namespace treeray {

class SceneDocument {
 public:
  // One object now: a base object (>= 0, its index in the file) or one
  // an edit brought (< 0).
  using Entry = int64_t;

  // Scans the scene file at `path` (which must stay as it is while the
  // document lives). Fails naming the byte offset where the JSON breaks.
  static absl::StatusOr<std::shared_ptr<const SceneDocument>> Index(const std::string& path);

  size_t object_count() const { return order_->size(); }
  // The current index of the object named `name`.
  std::optional<size_t> Find(const std::string& name) const;
  // A scene file of the settings (every key but "objects") and the objects
  // at `indexes` (current indexes, in that order).
  absl::StatusOr<std::string> Excerpt(const std::vector<size_t>& indexes) const;
  // The whole scene file as it now is.
  absl::Status Write(std::ostream& out) const;

  // What an edit made of an excerpt (Excerpt(`indexes`)): `settings` the
  // edited excerpt's keys but "objects"; per object of the edited excerpt
  // its index in the excerpt (-1 = inserted) and its text when its
  // geometry changed (inserted or moved; empty = as it was). Objects of
  // the excerpt that no entry names are removed; inserted ones go last.
  struct ExcerptEdit {
    std::string settings;
    std::vector<int> origin;
    std::vector<std::string> text;
    std::vector<std::string> names;          // per entry: its name ("" = none)
    std::vector<std::string> excerpt_names;  // per object of the excerpt before
  };
  std::shared_ptr<const SceneDocument> Edited(const std::vector<size_t>& indexes,
                                              const ExcerptEdit& edit) const;

 private:
  struct Base {
    std::string path;
    std::vector<uint64_t> begin, end;  // per object of the file: its bytes
  };
  SceneDocument() = default;
  absl::StatusOr<std::string> Text(Entry e) const;

  std::shared_ptr<const Base> base_;
  std::string settings_;  // "key": value, ... (no braces)
  // The objects now, in file order (shared by versions an edit did not
  // reorder: a move changes a text, not the order).
  std::shared_ptr<const std::vector<Entry>> order_;
  // Base objects whose text an edit replaced, and objects edits brought.
  std::shared_ptr<const absl::flat_hash_map<Entry, std::string>> replaced_;
  // Names of the file's objects, shared by every version, and what edits
  // changed of them (kGone: removed) or brought.
  std::shared_ptr<const absl::flat_hash_map<std::string, Entry>> names_;
  absl::flat_hash_map<std::string, Entry> name_delta_;
  Entry brought_ = 0;  // the last brought entry (-1, -2, ...)
};

}  // namespace treeray
