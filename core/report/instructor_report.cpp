#include "report/instructor_report.h"

#include "anatomy/cohort.h"
#include "common/atomic_file.h"
#include "common/error.h"
#include "env/patient_bank.h"
#include "probe/expert.h"
#include "usim/simulator.h"

#include <QBuffer>
#include <QDateTime>
#include <QImage>
#include <QPageLayout>
#include <QPageSize>
#include <QPainter>
#include <QPainterPath>
#include <QPdfWriter>
#include <QTextDocument>
#include <QUrl>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <regex>

namespace teesim::report {

namespace {

// The document is laid out in points (1/72 inch) on A4 with 15 mm margins: 510 x 757 pt.
constexpr int kImagePx = 130;                 // final and goal images in section 3 (1 px = 1 pt)
constexpr int kPlotWidthPx = 250, kPlotHeightPx = 160;  // two plots per row

QString h(const std::string& s) { return QString::fromStdString(s).toHtmlEscaped(); }

QString fixed(double v, int decimals = 1) { return QString::number(v, 'f', decimals); }

// "2026-12-15T15:32:33Z" as "2026-12-15 15:32 UTC".
QString when(const std::string& iso) {
    const QDateTime t = QDateTime::fromString(QString::fromStdString(iso), Qt::ISODate);
    return t.isValid() ? t.toUTC().toString("yyyy-MM-dd HH:mm") + QStringLiteral(" UTC") : h(iso);
}

QString modeShort(const progress::AttemptRecord& a) { return a.mode == "assessment" ? QStringLiteral("assessment") : QStringLiteral("practice"); }

QString resultText(const progress::AttemptRecord& a) {
    return a.score.passed ? QStringLiteral("passed") : QStringLiteral("not passed (%1)").arg(h(a.score.verdict));
}

QString attemptSummary(const progress::AttemptRecord& a) {
    return QStringLiteral("%1 · %2 mm / %3° · %4 s · path %5 mm · %6")
        .arg(modeShort(a), fixed(a.score.finalError.positionMm), fixed(a.score.finalError.angleDeg), fixed(a.score.metrics.seconds, 0),
             fixed(a.score.metrics.pathMm, 0), resultText(a));
}

QImage grey(const cv::Mat& m) {
    QImage img(m.cols, m.rows, QImage::Format_Grayscale8);
    for (int y = 0; y < m.rows; ++y) std::copy_n(m.ptr<uint8_t>(y), m.cols, img.scanLine(y));
    return img;
}

struct Series {
    QString name;
    QColor colour;
    std::vector<double> values;  // one per session (NaN = none)
};

// A line chart over the sessions (x = session number).
QImage linePlot(const QString& title, const QString& unit, const std::vector<Series>& series, double yMaxAtLeast) {
    QImage img(kPlotWidthPx, kPlotHeightPx, QImage::Format_RGB32);
    img.fill(Qt::white);
    QPainter p(&img);
    p.setRenderHint(QPainter::Antialiasing);
    const QRectF area(40, 24, kPlotWidthPx - 48, kPlotHeightPx - 48);
    size_t n = 0;
    double yMax = yMaxAtLeast;
    for (const auto& s : series) {
        n = std::max(n, s.values.size());
        for (double v : s.values)
            if (std::isfinite(v)) yMax = std::max(yMax, v);
    }
    yMax *= 1.1;
    p.setPen(Qt::black);
    QFont f = p.font();
    f.setPixelSize(10);
    p.setFont(f);
    p.drawText(QRectF(0, 2, kPlotWidthPx, 20), Qt::AlignHCenter, title);
    p.setPen(QColor(120, 120, 120));
    p.drawRect(area);
    for (int k = 0; k <= 4; ++k) {
        const double y = area.bottom() - area.height() * k / 4.0;
        p.drawText(QRectF(0, y - 8, 36, 16), Qt::AlignRight | Qt::AlignVCenter, QString::number(yMax * k / 4.0, 'g', 3));
        p.setPen(QColor(225, 225, 225));
        if (k > 0 && k < 4) p.drawLine(QPointF(area.left(), y), QPointF(area.right(), y));
        p.setPen(QColor(120, 120, 120));
    }
    p.drawText(QRectF(area.left(), area.bottom() + 4, area.width(), 16), Qt::AlignHCenter, QStringLiteral("session (%1)").arg(unit));
    auto x = [&](size_t i) { return n <= 1 ? area.center().x() : area.left() + area.width() * double(i) / double(n - 1); };
    auto y = [&](double v) { return area.bottom() - area.height() * v / yMax; };
    double legendX = area.left() + 6;
    for (const auto& s : series) {
        p.setPen(QPen(s.colour, 2));
        QPainterPath path;
        bool started = false;
        for (size_t i = 0; i < s.values.size(); ++i) {
            if (!std::isfinite(s.values[i])) continue;
            const QPointF pt(x(i), y(s.values[i]));
            if (!started) path.moveTo(pt), started = true;
            else path.lineTo(pt);
            p.drawEllipse(pt, 2.5, 2.5);
        }
        p.drawPath(path);
        p.drawText(QPointF(legendX, area.top() + 14), s.name);
        legendX += 12 + p.fontMetrics().horizontalAdvance(s.name) + 12;
    }
    return img;
}

// Patients for the images, one bank per cohort.
class Patients {
public:
    env::PatientContextPtr get(const std::string& cohort, const std::string& id) {
        auto& bank = m_banks[cohort];
        if (!bank) bank = std::make_unique<env::PatientBank>(anatomy::Cohort::byName(cohort));
        return bank->get(id);
    }

private:
    std::map<std::string, std::unique_ptr<env::PatientBank>> m_banks;
};

struct Context {
    const ReportOptions& options;
    std::map<std::string, const curriculum::Curriculum*> curricula;
    QTextDocument& doc;
    Patients patients;
    int images = 0;

    std::string cohortOf(const progress::AttemptRecord& a) const {
        const auto c = curricula.find(a.curriculum);
        if (c != curricula.end()) return c->second->cohort;
        return a.patient.rfind("LAA", 0) == 0 ? "laa" : "default";
    }
    QString taskName(const progress::AttemptRecord& a) const {
        const auto c = curricula.find(a.curriculum);
        if (c != curricula.end()) {
            const int i = c->second->taskIndex(a.taskId);
            if (i >= 0) return h(curriculum::taskTitle(c->second->tasks[size_t(i)]));
        }
        return h(a.taskId.empty() ? a.goalView : a.taskId);
    }
    QString addImage(const QImage& img) {
        const QString name = QStringLiteral("img%1.png").arg(images++);
        doc.addResource(QTextDocument::ImageResource, QUrl(name), img);
        return name;
    }
};

QString summarySection(Context& c, const std::vector<progress::AttemptRecord>& attempts) {
    QString html = QStringLiteral("<h2>1. Tasks: best and last attempt</h2>");
    std::vector<std::string> order;  // curricula in the options' order, then others as met
    for (const auto& cu : c.options.curricula) order.push_back(cu.id);
    for (const auto& a : attempts)
        if (std::find(order.begin(), order.end(), a.curriculum) == order.end()) order.push_back(a.curriculum);
    for (const auto& id : order) {
        std::map<std::string, std::pair<const progress::AttemptRecord*, const progress::AttemptRecord*>> byTask;  // best, last
        std::vector<std::string> tasks;
        for (const auto& a : attempts) {
            if (a.curriculum != id) continue;
            auto& [best, last] = byTask[a.taskId];
            if (!best) tasks.push_back(a.taskId);
            if (!best || curriculum::betterScore(a.score, best->score)) best = &a;
            last = &a;
        }
        if (tasks.empty()) continue;
        const auto cu = c.curricula.find(id);
        html += QStringLiteral("<h3>%1</h3>").arg(cu != c.curricula.end() ? h(cu->second->title) : id.empty() ? QStringLiteral("Free practice") : h(id));
        if (cu != c.curricula.end()) {  // the curriculum's order
            std::vector<std::string> ordered;
            for (const auto& t : cu->second->tasks)
                if (byTask.count(t.id)) ordered.push_back(t.id);
            for (const auto& t : tasks)
                if (std::find(ordered.begin(), ordered.end(), t) == ordered.end()) ordered.push_back(t);
            tasks = ordered;
        }
        html += QStringLiteral("<table border='1' cellspacing='0' cellpadding='3' width='100%'><tr><th>Task</th><th>Best</th><th>Last</th></tr>");
        for (const auto& t : tasks) {
            const auto& [best, last] = byTask.at(t);
            html += QStringLiteral("<tr><td>%1</td><td>%2</td><td>%3</td></tr>").arg(c.taskName(*best), attemptSummary(*best), attemptSummary(*last));
        }
        html += QStringLiteral("</table>");
    }
    return html;
}

QString curvesSection(Context& c, const std::vector<progress::SessionRecord>& sessions, const std::vector<progress::AttemptRecord>& attempts) {
    std::vector<double> pos, ang, time, path, pass;
    QString rows;
    int number = 0;
    for (const auto& s : sessions) {
        double sp = 0, sa = 0, st = 0, sl = 0, sn = 0, passed = 0;
        for (const auto& a : attempts)
            if (a.sessionId == s.id) {
                sp += a.score.finalError.positionMm, sa += a.score.finalError.angleDeg, st += a.score.metrics.seconds;
                sl += a.score.metrics.pathMm, passed += a.score.passed, ++sn;
            }
        if (sn == 0) continue;
        ++number;
        pos.push_back(sp / sn), ang.push_back(sa / sn), time.push_back(st / sn), path.push_back(sl / sn), pass.push_back(100 * passed / sn);
        rows += QStringLiteral("<tr><td>%1</td><td>%2</td><td>%3 %4</td><td>%5</td><td>%6 / %7</td></tr>")
                    .arg(number)
                    .arg(when(s.started))
                    .arg(h(s.curriculum.empty() ? "free practice" : s.curriculum), h(s.mode))
                    .arg(int(sn))
                    .arg(fixed(pass.back(), 0) + "%", fixed(pos.back()) + " mm, " + fixed(ang.back()) + "°");
    }
    QString html = QStringLiteral("<h2>2. Learning curves over %1 sessions</h2><p>Means per session.</p>").arg(number);
    const QString errors = c.addImage(linePlot(QStringLiteral("Final errors"), QStringLiteral("mm, degrees"),
                                               {{"position mm", QColor(41, 128, 185), pos}, {"angle °", QColor(192, 57, 43), ang}}, 10));
    const QString times = c.addImage(linePlot(QStringLiteral("Time per attempt"), QStringLiteral("s"), {{"time s", QColor(39, 174, 96), time}}, 10));
    const QString paths = c.addImage(linePlot(QStringLiteral("Path length of the tip"), QStringLiteral("mm"), {{"path mm", QColor(142, 68, 173), path}}, 10));
    const QString passes = c.addImage(linePlot(QStringLiteral("Pass rate"), QStringLiteral("%"), {{"passed %", QColor(211, 84, 0), pass}}, 100));
    html += QStringLiteral("<table cellspacing='4'><tr><td><img src='%1'></td><td><img src='%2'></td></tr><tr><td><img src='%3'></td><td><img src='%4'></td></tr></table>")
                .arg(errors, times, paths, passes);
    html += QStringLiteral("<table border='1' cellspacing='0' cellpadding='2'><tr><th>#</th><th>Started</th><th>Curriculum, mode</th><th>Attempts</th>"
                           "<th>Passed / mean errors</th></tr>%1</table>")
                .arg(rows);
    return html;
}

QString attemptBlock(Context& c, const progress::ProgressDb& db, const progress::AttemptRecord& listed, int number) {
    const progress::AttemptRecord a = db.attempt(listed.id);
    QString images, expert;
    try {
        const std::string cohort = c.cohortOf(a);
        const env::PatientContextPtr ctx = c.patients.get(cohort, a.patient);
        const probe::ProbeState finalState = a.trajectory.empty() ? a.startState : a.trajectory.back().state;
        const QImage finalImage = grey(ctx->simulator->render(ctx->kinematics->forward(finalState).plane, kImagePx, kImagePx, 0).bmode);
        env::PatientContextPtr goalCtx = ctx;
        probe::ProbeState goalState = a.goalState;
        if (!a.templatePatient.empty()) {
            goalCtx = c.patients.get(cohort, a.templatePatient);
            goalState = goalCtx->viewStates.at(a.goalView);
        }
        const QImage goalImage = grey(goalCtx->simulator->render(goalCtx->kinematics->forward(goalState).plane, kImagePx, kImagePx, 0).bmode);
        images = QStringLiteral("<td width='%4' valign='top'><img src='%1'><br>final image</td><td width='%4' valign='top'><img src='%2'><br>goal%3</td>")
                     .arg(c.addImage(finalImage), c.addImage(goalImage),
                          a.templatePatient.empty() ? QString() : QStringLiteral(" (template %1)").arg(h(a.templatePatient)))
                     .arg(kImagePx + 6);
        const probe::ExpertPath e = probe::expertPath(*ctx->kinematics, ctx->limits, a.startState, a.goalState);
        expert = QStringLiteral("Expert reference (autopilot on the exact hint, same start): %1 moves, path %2 mm, %3 — the trainee: %4 inputs, path %5 mm.")
                     .arg(e.moves())
                     .arg(fixed(e.pathMm, 0))
                     .arg(e.reached ? QStringLiteral("reached") : QStringLiteral("ends %1 mm / %2° away").arg(fixed(e.finalError.positionMm), fixed(e.finalError.angleDeg)))
                     .arg(std::count_if(a.trajectory.begin(), a.trajectory.end(), [](const auto& s) { return s.inputDof >= 0; }))
                     .arg(fixed(a.score.metrics.pathMm, 0));
    } catch (const std::exception& ex) {
        images = QStringLiteral("<td colspan='2'>images not available: %1</td>").arg(h(ex.what()));
    }
    const auto& m = a.score.metrics;
    const QString text =
        QStringLiteral("<b>Attempt %1</b> · %2 · %3 · patient %4<br>%5<br>Result: %6, %7 mm / %8° from the expert pose (pass within %9 mm / %10°)<br>"
                       "Time %11 s of %12 s · path %13 mm · %14 movements · %15 peak movements · idle %16 s%17<br>%18")
            .arg(number)
            .arg(when(a.started), modeShort(a) + (a.guidance ? QStringLiteral(", guidance allowed") : QStringLiteral(", no guidance")), h(a.patient),
                 c.taskName(a), resultText(a), fixed(a.score.finalError.positionMm), fixed(a.score.finalError.angleDeg))
            .arg(fixed(a.pass.positionMm), fixed(a.pass.angleDeg), fixed(m.seconds, 0), fixed(a.timeLimitS, 0), fixed(m.pathMm, 0))
            .arg(m.movements)
            .arg(m.peakMovements)
            .arg(fixed(m.idleS, 0), a.autopilot ? QStringLiteral(" · the autopilot moved the probe") : QString(), expert);
    return QStringLiteral("<table cellpadding='3' width='100%'><tr>%1<td valign='top'>%2</td></tr></table>").arg(images, text);
}

} // namespace

int pdfPageCount(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return -1;
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    const std::regex page("/Type\\s*/Page[^s]");
    return int(std::distance(std::sregex_iterator(text.begin(), text.end(), page), std::sregex_iterator()));
}

ReportResult writeInstructorReport(const progress::ProgressDb& db, const ReportOptions& o) {
    const auto trainee = db.findTrainee(o.trainee);
    if (!trainee) {
        std::string known;
        for (const auto& t : db.trainees()) known += (known.empty() ? "" : ", ") + t.name;
        throw Error(db.path() + ": no trainee '" + o.trainee + "' (trainees: " + (known.empty() ? "none yet" : known) + ")");
    }
    const auto attempts = db.attempts(*trainee);
    const auto sessions = db.sessions(*trainee);
    QTextDocument doc;
    QFont font = doc.defaultFont();
    font.setPointSizeF(9);
    doc.setDefaultFont(font);
    Context c{o, {}, doc, {}, 0};
    for (const auto& cu : o.curricula) c.curricula[cu.id] = &cu;

    QString html = QStringLiteral("<h1>Instructor report: %1</h1><p>TEE navigation trainer · %2 sessions, %3 attempts · generated %4 UTC from %5</p>")
                       .arg(h(o.trainee))
                       .arg(sessions.size())
                       .arg(attempts.size())
                       .arg(QDateTime::currentDateTimeUtc().toString("yyyy-MM-dd HH:mm"), h(db.path()));
    html += summarySection(c, attempts);
    html += QStringLiteral("<div style='page-break-before: always'></div>") + curvesSection(c, sessions, attempts);
    for (size_t i = 0; i < attempts.size(); ++i) {
        if (i % kAttemptsPerPage == 0)
            html += QStringLiteral("<div style='page-break-before: always'></div>") +
                    (i == 0 ? QStringLiteral("<h2>3. Attempts, with the expert reference</h2>") : QString());
        html += attemptBlock(c, db, attempts[i], int(i + 1));
    }
    doc.setHtml(html);

    QByteArray bytes;
    {
        QBuffer buffer(&bytes);
        buffer.open(QIODevice::WriteOnly);
        QPdfWriter writer(&buffer);
        writer.setPageSize(QPageSize(QPageSize::A4));
        writer.setPageMargins(QMarginsF(15, 15, 15, 15), QPageLayout::Millimeter);
        writer.setResolution(72);  // one device pixel per point: the layout's units
        writer.setTitle(QStringLiteral("Instructor report: %1").arg(QString::fromStdString(o.trainee)));
        writer.setCreator(QStringLiteral("TEE navigation trainer"));
        doc.setPageSize(writer.pageLayout().paintRectPoints().size());
        doc.print(&writer);
    }
    writeFileAtomic(o.outPath, std::vector<unsigned char>(bytes.begin(), bytes.end()));
    ReportResult r;
    r.pages = pdfPageCount(o.outPath);
    r.attempts = int(attempts.size());
    r.sessions = int(sessions.size());
    r.text = doc.toPlainText().toStdString();
    return r;
}

} // namespace teesim::report
