// egoflow — camera ego-motion sensor tools: replay recorded flights, score them, sensor limits.
#include <cstdio>

#include "commands.hpp"
#include "egoflow/version.hpp"

int main(int argc, char** argv) {
  CLI::App app{"egoflow: velocity from a ground-facing camera's motion vectors"};
  app.set_version_flag("--version", egoflow::version_string());
  app.require_subcommand(1);
  egoflow::tool::add_replay(app);
  egoflow::tool::add_score(app);
  egoflow::tool::add_limits(app);
  egoflow::tool::add_sim(app);
  egoflow::tool::add_show(app);
#ifdef EGOFLOW_TOOL_LIVE
  egoflow::tool::add_live(app);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {  // recorded::FormatError, SourceError, a device's error: exit 2
    std::fprintf(stderr, "egoflow: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
