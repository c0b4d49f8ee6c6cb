// Fuzz target: the trainee progress database (an SQLite file the trainer and `tee-cli report`
// read): opened, then every trainee, session and attempt with its trajectory read back.
#include "fuzz_target.h"
#include "progress/progress_db.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "progress.sqlite");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] {
        teesim::progress::ProgressDb db(path);
        for (const auto& t : db.trainees()) {
            (void)db.sessions(t.id);
            for (const auto& a : db.attempts(t.id)) (void)db.attempt(a.id);
        }
    });
    return 0;
}
