// The trainer window's free-practice session: each goal picked is an attempt, timed until the
// goal is reached or left, listed in the session table and exported as .csv or .json
// ("tee-training-session", docs/ARCHITECTURE.md §8).

#include "ui/trainer_window.h"

#include "common/atomic_file.h"
#include "common/json_util.h"

#include <QTableWidget>

namespace teesim::ui {

void TrainerWindow::finishAttempt(bool reached) {
    if (!m_attempt) return;
    if (!reached && m_attempt->moves == 0) {  // a goal looked at and left untouched is no attempt
        m_attempt.reset();
        return;
    }
    Attempt a = *m_attempt;
    a.seconds = m_attemptClock.elapsed() / 1000.0;
    a.finalPositionMm = m_lastError.positionMm;
    a.finalAngleDeg = m_lastError.angleDeg;
    a.reached = reached;
    m_attempts.push_back(a);
    m_attempt.reset();
    refreshSessionTable();
}

void TrainerWindow::refreshSessionTable() {
    m_sessionTable->setRowCount(int(m_attempts.size()));
    for (int r = 0; r < int(m_attempts.size()); ++r) {
        const Attempt& a = m_attempts[size_t(r)];
        const QStringList cells = {a.patient, a.goal, QString::number(a.seconds, 'f', 1), QString::number(a.pathMm, 'f', 1),
                                   QString::number(a.moves), QString::number(a.finalPositionMm, 'f', 1),
                                   QString::number(a.finalAngleDeg, 'f', 1),
                                   a.reached ? (a.autopilot ? QStringLiteral("reached (autopilot)") : QStringLiteral("reached"))
                                             : QStringLiteral("abandoned")};
        for (int c = 0; c < cells.size(); ++c) m_sessionTable->setItem(r, c, new QTableWidgetItem(cells[c]));
    }
}

void TrainerWindow::exportSession(const QString& path) const { writeSessionFile(path, m_attempts); }

void writeSessionFile(const QString& path, const std::vector<Attempt>& attempts) {
    std::string out;
    if (path.endsWith(".json", Qt::CaseInsensitive)) {
        Json rows = Json::array();
        for (const auto& a : attempts)
            rows.push_back({{"patient", a.patient.toStdString()}, {"goal", a.goal.toStdString()}, {"seconds", a.seconds},
                            {"path_mm", a.pathMm}, {"moves", a.moves}, {"final_position_mm", a.finalPositionMm},
                            {"final_angle_deg", a.finalAngleDeg}, {"reached", a.reached}, {"autopilot", a.autopilot}});
        out = Json{{"format", "tee-training-session"}, {"version", 1}, {"attempts", rows}}.dump(2) + "\n";
    } else {
        out = "patient,goal,seconds,path_mm,moves,final_position_mm,final_angle_deg,reached,autopilot\n";
        for (const auto& a : attempts)
            out += QString("%1,%2,%3,%4,%5,%6,%7,%8,%9\n")
                       .arg(a.patient, a.goal)
                       .arg(a.seconds, 0, 'f', 3)
                       .arg(a.pathMm, 0, 'f', 3)
                       .arg(a.moves)
                       .arg(a.finalPositionMm, 0, 'f', 3)
                       .arg(a.finalAngleDeg, 0, 'f', 3)
                       .arg(int(a.reached))
                       .arg(int(a.autopilot))
                       .toStdString();
    }
    writeFileAtomic(path.toStdString(), out);
}

} // namespace teesim::ui
