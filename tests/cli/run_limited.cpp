// Runs a command, passes its exit code through, and fails if its peak resident memory exceeds
// a limit: `run_limited MAX_KB cmd args...` (issue 3: egoflow replay ≤ 10 MB).
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: run_limited MAX_KB command [args...]\n");
    return 2;
  }
  const long max_kb = std::atol(argv[1]);
  const pid_t pid = fork();
  if (pid == 0) {
    execvp(argv[2], argv + 2);
    std::perror("exec");
    _exit(127);
  }
  int status = 0;
  rusage ru{};
  if (wait4(pid, &status, 0, &ru) < 0) return 2;
  std::printf("peak_rss_kb=%ld (limit %ld)\n", ru.ru_maxrss, max_kb);
  if (!WIFEXITED(status)) return 3;
  if (ru.ru_maxrss > max_kb) return 4;
  return WEXITSTATUS(status);
}
