// Whole small files replaced atomically: readers see the old contents or the new, never a part.
#pragma once

#include <string>
#include <string_view>

#include "common/util/status.h"

namespace cotrain {

// Writes `contents` to a temporary file beside `path` (its name unique to this process and call,
// so that processes sharing a directory do not collide) and renames it over `path`. Internal,
// naming the file, when either step fails; the temporary file is then removed.
Status WriteFileAtomically(const std::string& path, std::string_view contents);

}  // namespace cotrain
