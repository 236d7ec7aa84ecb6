// A renumbering of kept element ids, as an edit tells every slot after
// objects before them were removed (wire::IdRange).
#pragma once

#include <cstdint>

#include "common/element.h"

namespace treeray {

// Kept ids [first, first + count) become [to, to + count).
struct IdRange {
  ElementId first = 0;
  uint32_t count = 0;
  ElementId to = 0;
};

}  // namespace treeray
