#include "common/util/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>

namespace cotrain {

Status WriteFileBytes(const std::string& path, std::string_view bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Internal("cannot create '" + path + "': " + std::strerror(errno));
  // A failed write leaves no partial file behind (a regular file only: never unlink a device).
  struct stat st {};
  const bool regular = ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode);
  const auto fail = [&](const std::string& what, int err) {
    if (regular) ::unlink(path.c_str());
    return Internal(what + ": " + std::strerror(err));
  };
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      return fail("cannot write '" + path + "' (" + std::to_string(done) + " of " +
                      std::to_string(bytes.size()) + " bytes written)",
                  err);
    }
    done += static_cast<size_t>(n);
  }
  if (::close(fd) != 0) return fail("cannot write '" + path + "'", errno);
  return OkStatus();
}

Status WriteFileAtomically(const std::string& path, std::string_view contents) {
  namespace fs = std::filesystem;
  static std::atomic<unsigned> calls{0};
  const std::string tmp =
      path + ".tmp-" + std::to_string(getpid()) + "-" + std::to_string(calls.fetch_add(1));
  COTRAIN_RETURN_IF_ERROR(WriteFileBytes(tmp, contents));
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(tmp, ec);
    return Internal("cannot rename '" + tmp + "' to '" + path + "': " + why);
  }
  return OkStatus();
}

}  // namespace cotrain
