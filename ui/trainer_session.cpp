// The trainer window's free-practice session: each goal picked is an attempt (the controller's),
// listed in the session table and exported as .csv or .json ("tee-training-session",
// docs/ARCHITECTURE.md §8).

#include "ui/trainer_window.h"

#include <QTableWidget>

namespace teesim::ui {

void TrainerWindow::finishAttempt(bool reached) {
    m_c.finishAttempt(reached);
    refreshSessionTable();
}

void TrainerWindow::refreshSessionTable() {
    const std::vector<Attempt>& attempts = m_c.attempts();
    m_sessionTable->setRowCount(int(attempts.size()));
    for (int r = 0; r < int(attempts.size()); ++r) {
        const Attempt& a = attempts[size_t(r)];
        const QStringList cells = {a.patient, a.goal, QString::number(a.seconds, 'f', 1), QString::number(a.pathMm, 'f', 1),
                                   QString::number(a.moves), QString::number(a.finalPositionMm, 'f', 1),
                                   QString::number(a.finalAngleDeg, 'f', 1),
                                   a.reached ? (a.autopilot ? QStringLiteral("reached (autopilot)") : QStringLiteral("reached"))
                                             : QStringLiteral("abandoned")};
        for (int c = 0; c < cells.size(); ++c) m_sessionTable->setItem(r, c, new QTableWidgetItem(cells[c]));
    }
}

void TrainerWindow::exportSession(const QString& path) const { writeSessionFile(path, m_c.attempts()); }

} // namespace teesim::ui
