#include "commands.h"

#include "cli_args.h"
#include "common/error.h"
#include "progress/progress_db.h"
#include "report/instructor_report.h"
#include "curriculum/curriculum.h"

#include <QFileInfo>
#include <QGuiApplication>

#include <cstdio>
#include <iostream>
#include <memory>

namespace teesim::app {

const char* const kReportUsage =
    "usage: tee-cli report --trainee NAME --out REPORT.pdf [--db PATH] [--curricula DIRS]\n"
    "       tee-cli report --list [--db PATH]\n"
    "\n"
    "The instructor's report of a trainee as a PDF: each task's best and last attempt per\n"
    "curriculum, learning curves over the sessions, and every attempt's final image beside the\n"
    "goal image with the expert reference (the autopilot on the exact hint from the same start).\n"
    "\n"
    "  --trainee NAME      the trainee, as entered in the trainer\n"
    "  --out PATH          the PDF to write (atomically)\n"
    "  --db PATH           the progress database [$TEE_PROGRESS_DB or ~/.local/share/tee-trainer/progress.sqlite]\n"
    "  --curricula DIRS    folders of curricula naming the tasks (comma-separated)\n"
    "                      [the shipped ones and ~/.local/share/tee-trainer/curricula]\n"
    "  --list              list the database's trainees and their attempt counts\n";

int cmdReport(const std::vector<std::string>& argv) {
    const Args args(argv, {"trainee", "out", "db", "curricula"}, {"help", "list"});
    if (args.has("help")) {
        std::cout << kReportUsage;
        return 0;
    }
    if (!args.has("list") && (!args.has("trainee") || !args.has("out"))) throw UsageError("report needs --trainee NAME and --out REPORT.pdf (or --list)");
    // Fonts and the PDF writer need a GUI application; no display is used.
    if (qEnvironmentVariableIsEmpty("QT_QPA_PLATFORM")) qputenv("QT_QPA_PLATFORM", "offscreen");
    static int qtArgc = 1;
    static char name[] = "tee-cli";
    static char* qtArgv[] = {name, nullptr};
    QGuiApplication app(qtArgc, qtArgv);
    const std::string dbPath = args.get("db", progress::ProgressDb::defaultPath());
    if (!QFileInfo::exists(QString::fromStdString(dbPath))) throw Error(dbPath + ": no progress database here (the trainer creates it with the first stored attempt)");
    const progress::ProgressDb db(dbPath);
    if (args.has("list")) {
        std::printf("# %s\n", dbPath.c_str());
        for (const auto& t : db.trainees())
            std::printf("%s\t%zu sessions\t%zu attempts\n", t.name.c_str(), db.sessions(t.id).size(), db.attempts(t.id).size());
        return 0;
    }
    report::ReportOptions o;
    o.trainee = args.get("trainee");
    o.outPath = args.get("out");
    std::vector<std::string> errors;
    o.curricula = curriculum::loadCurricula(args.has("curricula") ? args.getList("curricula") : progress::defaultCurriculaDirs(), errors);
    for (const auto& e : errors) std::fprintf(stderr, "tee-cli report: curriculum not used: %s\n", e.c_str());
    const report::ReportResult r = report::writeInstructorReport(db, o);
    std::printf("report of %s: %d sessions, %d attempts, %d pages -> %s\n", o.trainee.c_str(), r.sessions, r.attempts, r.pages, o.outPath.c_str());
    return 0;
}

} // namespace teesim::app
