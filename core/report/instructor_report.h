#pragma once
// The instructor's report on one trainee, as a PDF (Qt's QTextDocument printed by QPdfWriter;
// needs a QGuiApplication, the offscreen platform will do):
//  1. per curriculum, each task's best and last attempt;
//  2. learning curves over the trainee's sessions: errors, time, path length and pass rate;
//  3. every attempt (newest last) with its final image beside the goal image, and the expert
//     reference on the same task: the autopilot on the exact hint from the same start.
// Written atomically.

#include "progress/progress_db.h"
#include "curriculum/curriculum.h"

#include <string>
#include <vector>

namespace teesim::report {

inline constexpr int kAttemptsPerPage = 3;  // section 3's layout: one page per this many attempts

struct ReportOptions {
    std::string trainee;                              // as stored in the database
    std::string outPath;                              // the PDF
    std::vector<curriculum::Curriculum> curricula;      // names the tasks (attempts of unknown curricula are listed by ID)
};

struct ReportResult {
    int pages = 0;       // of the PDF written
    int attempts = 0;
    int sessions = 0;
    std::string text;    // the document's plain text
};

// Throws teesim::Error for an unknown trainee (naming the known ones) or an unwritable output.
ReportResult writeInstructorReport(const progress::ProgressDb& db, const ReportOptions& options);

// Pages of a PDF file written by Qt (its /Type /Page objects); -1 when it cannot be read.
int pdfPageCount(const std::string& path);

} // namespace teesim::report
