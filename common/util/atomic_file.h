// Writing whole files: the one writer of every persistent file (checkpoints, exports, the pool,
// markers, port files), so that each names the OS reason when it fails and leaves no part behind.
#pragma once

#include <string>
#include <string_view>

#include "common/util/status.h"

namespace cotrain {

// Creates or truncates `path` and writes `bytes`. On failure Internal names the file, how much
// was written and the OS reason ("No space left on device"), and a regular file is removed, so
// that no partial file is left. Not atomic: readers may see a part while it writes.
Status WriteFileBytes(const std::string& path, std::string_view bytes);

// Writes `contents` to a temporary file beside `path` (its name unique to this process and call,
// so that processes sharing a directory do not collide) and renames it over `path`: readers see
// the old contents or the new, never a part. Internal, naming the file and the OS reason, when
// either step fails; the temporary file is then removed.
Status WriteFileAtomically(const std::string& path, std::string_view contents);

}  // namespace cotrain
