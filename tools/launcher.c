// The `frontier-seg` command: runs the CLI's executable (FS_CLI_RELPATH, relative to this file's
// directory) with glibc's malloc on transparent huge pages and OpenMP waiting passively. glibc reads its tunables only when a
// program starts, so the CLI cannot ask for this itself, and re-executing itself would pay its
// start-up (0.2 s of dynamic loading) twice; this program links libc only. Why: a 40-frame
// MobileNetV2 command first-touches ~150 MB of heap, and on a VM each 4 KB page fault costs
// microseconds — 42.6k -> 10.5k faults, 2.95 -> 2.77 s over 6 alternating pairs (README, Speed).
// A user's own GLIBC_TUNABLES is kept; one that names glibc.malloc.hugetlb (=0 turns it off) wins.
#define _GNU_SOURCE
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char kTunable[] = "glibc.malloc.hugetlb=1";

int main(int argc, char** argv) {
  (void)argc;
  char path[PATH_MAX];
  const ssize_t n = readlink("/proc/self/exe", path, sizeof path - 1);
  if (n <= 0) {
    fprintf(stderr, "frontier-seg: error: /proc/self/exe: cannot find this program's own path (%s)\n", strerror(errno));
    return 127;
  }
  path[n] = '\0';
  char* slash = strrchr(path, '/');
  const size_t dir = slash ? (size_t)(slash - path) + 1 : 0;
  if (dir + sizeof FS_CLI_RELPATH > sizeof path) {
    fprintf(stderr, "frontier-seg: error: %s: path too long\n", path);
    return 127;
  }
  memcpy(path + dir, FS_CLI_RELPATH, sizeof FS_CLI_RELPATH);

  const char* user = getenv("GLIBC_TUNABLES");
  if (!user || !strstr(user, "glibc.malloc.hugetlb")) {
    const size_t len = (user ? strlen(user) + 1 : 0) + sizeof kTunable;
    char* value = malloc(len);
    if (value) {
      snprintf(value, len, "%s%s%s", user ? user : "", user ? ":" : "", kTunable);
      setenv("GLIBC_TUNABLES", value, 1);  // copies it
      free(value);
    }
  }
  // libgomp's default spin-waiting (GOMP_SPINCOUNT 300000 before a waiting thread sleeps) makes
  // every OpenMP barrier burn a core: on a robot computer shared with other processes that turned
  // a 2 s ViT forward into 26 s, and even on an idle machine the 40-frame MobileNetV2 command runs
  // 2.78 -> 2.60 s passive (README, "OpenMP waiting"). libgomp reads the policy when it loads,
  // so it is set here, before the CLI starts. (The CLI's own attempt, a .preinit_array setenv,
  // never took effect: libc's initialiser, which runs after it, resets environ to the original
  // block.) A user's OMP_WAIT_POLICY or GOMP_SPINCOUNT wins.
  if (!getenv("OMP_WAIT_POLICY") && !getenv("GOMP_SPINCOUNT")) setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
  execv(path, argv);
  fprintf(stderr, "frontier-seg: error: %s: cannot run the CLI's executable (%s); the build or installation is incomplete\n", path,
          strerror(errno));
  return 127;
}
