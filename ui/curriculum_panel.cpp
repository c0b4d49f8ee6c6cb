#include "ui/curriculum_panel.h"

#include <QComboBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QLineEdit>
#include <QListWidget>
#include <QPushButton>
#include <QSlider>
#include <QVBoxLayout>

#include <cmath>

namespace teesim::ui {

namespace {
constexpr int kComboChars = 28;  // as the side panel's other drop-downs

// The bars above the images: a row with a bold title first.
QHBoxLayout* barLayout(QWidget* bar, QLabel*& title) {
    auto* h = new QHBoxLayout(bar);
    h->setContentsMargins(8, 4, 8, 4);
    title = new QLabel(bar);
    QFont f = title->font();
    f.setBold(true);
    title->setFont(f);
    return h;
}

QString clock(double seconds) {
    const int s = std::max(0, int(std::ceil(seconds)));
    return QStringLiteral("%1:%2").arg(s / 60).arg(s % 60, 2, 10, QChar('0'));
}
} // namespace

CurriculumPanel::CurriculumPanel(QWidget* parent) : QWidget(parent) {
    auto* form = new QFormLayout(this);
    m_trainee = new QLineEdit(this);
    m_trainee->setObjectName("trainee");
    m_trainee->setPlaceholderText(QStringLiteral("Your name (progress is kept under it)"));
    form->addRow(QStringLiteral("Trainee"), m_trainee);
    connect(m_trainee, &QLineEdit::editingFinished, this, [this] { Q_EMIT traineeChanged(); });
    m_curriculum = new QComboBox(this);
    m_curriculum->setObjectName("curriculum");
    m_curriculum->setFocusPolicy(Qt::NoFocus);
    m_curriculum->setSizeAdjustPolicy(QComboBox::AdjustToMinimumContentsLengthWithIcon);
    m_curriculum->setMinimumContentsLength(kComboChars);
    form->addRow(QStringLiteral("Curriculum"), m_curriculum);
    m_mode = new QComboBox(this);
    m_mode->setObjectName("mode");
    m_mode->setFocusPolicy(Qt::NoFocus);
    m_mode->addItem(QStringLiteral("Practice (guidance where the task allows it)"), false);
    m_mode->addItem(QStringLiteral("Assessment (no guidance, no errors shown; scored)"), true);
    m_mode->setSizeAdjustPolicy(QComboBox::AdjustToMinimumContentsLengthWithIcon);
    m_mode->setMinimumContentsLength(kComboChars);
    form->addRow(QStringLiteral("Mode"), m_mode);
    m_description = new QLabel(this);
    m_description->setWordWrap(true);
    form->addRow(m_description);
    m_tasks = new QListWidget(this);
    m_tasks->setObjectName("tasks");
    m_tasks->setFocusPolicy(Qt::NoFocus);
    m_tasks->setMinimumHeight(160);
    m_tasks->setWordWrap(true);
    m_tasks->setHorizontalScrollBarPolicy(Qt::ScrollBarAlwaysOff);
    form->addRow(m_tasks);
    m_progress = new QLabel(this);
    m_progress->setWordWrap(true);
    form->addRow(m_progress);
    m_start = new QPushButton(QStringLiteral("Start the task"), this);
    m_start->setObjectName("start_task");
    m_start->setFocusPolicy(Qt::NoFocus);
    form->addRow(m_start);
    auto* row = new QWidget(this);
    auto* h = new QHBoxLayout(row);
    h->setContentsMargins(0, 0, 0, 0);
    m_report = new QPushButton(QStringLiteral("Report…"), row);
    m_report->setObjectName("report");
    m_replay = new QPushButton(QStringLiteral("Replay…"), row);
    m_replay->setObjectName("replay");
    for (auto* b : {m_report, m_replay}) {
        b->setFocusPolicy(Qt::NoFocus);
        h->addWidget(b);
    }
    form->addRow(row);
    m_database = new QLabel(this);
    m_database->setWordWrap(true);
    m_database->setObjectName("database_status");
    form->addRow(QStringLiteral("Progress"), m_database);
    m_loadErrors = new QLabel(this);
    m_loadErrors->setWordWrap(true);
    m_loadErrors->setStyleSheet("color: #c0392b");
    m_loadErrors->hide();
    form->addRow(m_loadErrors);

    connect(m_curriculum, &QComboBox::currentIndexChanged, this, [this](int) {
        const auto* c = curriculum();
        m_description->setText(c ? QString::fromStdString(c->description) : QString());
        m_standings.clear();
        setStandings({});
        Q_EMIT curriculumChanged();
    });
    connect(m_mode, &QComboBox::currentIndexChanged, this, [this](int) {
        setStandings(m_standings);
        Q_EMIT modeChanged();
    });
    connect(m_start, &QPushButton::clicked, this, [this] {
        if (selectedTask() >= 0) Q_EMIT startRequested(selectedTask());
    });
    connect(m_tasks, &QListWidget::itemDoubleClicked, this, [this](QListWidgetItem*) {
        if (selectedTask() >= 0 && m_start->isEnabled()) Q_EMIT startRequested(selectedTask());
    });
    connect(m_report, &QPushButton::clicked, this, [this] { Q_EMIT reportRequested(); });
    connect(m_replay, &QPushButton::clicked, this, [this] { Q_EMIT replayRequested(); });
}

void CurriculumPanel::setCurricula(const std::vector<curriculum::Curriculum>& curricula, const QStringList& loadErrors) {
    m_curricula = curricula;
    {
        const QSignalBlocker block(m_curriculum);
        m_curriculum->clear();
        for (const auto& c : m_curricula) m_curriculum->addItem(QString::fromStdString(c.title), QString::fromStdString(c.id));
    }
    m_loadErrors->setText(loadErrors.isEmpty() ? QString() : QStringLiteral("Not loaded: ") + loadErrors.join("\n"));
    m_loadErrors->setVisible(!loadErrors.isEmpty());
    const auto* c = curriculum();
    m_description->setText(c ? QString::fromStdString(c->description) : QStringLiteral("No curricula found."));
    setStandings({});
}

const curriculum::Curriculum* CurriculumPanel::curriculum() const {
    const int i = m_curriculum->currentIndex();
    return i >= 0 && i < int(m_curricula.size()) ? &m_curricula[size_t(i)] : nullptr;
}

void CurriculumPanel::setCurriculum(const QString& id) {
    const int i = m_curriculum->findData(id);
    if (i >= 0) m_curriculum->setCurrentIndex(i);
}

QString CurriculumPanel::trainee() const { return m_trainee->text().trimmed(); }
void CurriculumPanel::setTrainee(const QString& name) {
    m_trainee->setText(name);
    Q_EMIT traineeChanged();
}

void CurriculumPanel::setKnownTrainees(const QStringList& names) {
    m_trainee->setToolTip(names.isEmpty() ? QString() : QStringLiteral("Trainees in this database: ") + names.join(", "));
}

bool CurriculumPanel::assessment() const { return m_mode->currentData().toBool(); }
void CurriculumPanel::setAssessment(bool on) { m_mode->setCurrentIndex(m_mode->findData(on)); }

int CurriculumPanel::selectedTask() const { return m_tasks->currentRow(); }
void CurriculumPanel::selectTask(int index) { m_tasks->setCurrentRow(index); }

QString CurriculumPanel::taskText(int index) const {
    const auto* c = curriculum();
    if (!c || index < 0 || index >= int(c->tasks.size())) return {};
    const curriculum::CurriculumTask& t = c->tasks[size_t(index)];
    const TaskStanding s = index < int(m_standings.size()) ? m_standings[size_t(index)] : TaskStanding{};
    const bool passed = assessment() ? s.passedAssessment : (s.passedPractice || s.passedAssessment);
    QString mark = passed ? QStringLiteral("✓") : s.attempts > 0 ? QStringLiteral("✗") : QStringLiteral("·");
    QString text = QStringLiteral("%1 %2. %3").arg(mark).arg(index + 1).arg(QString::fromStdString(curriculum::taskTitle(t)));
    if (!t.guidance) text += QStringLiteral(" (unguided)");
    if (s.attempts > 0)
        text += QStringLiteral("\n      best %1 mm / %2°, %3 attempt%4")
                    .arg(s.bestPositionMm, 0, 'f', 1)
                    .arg(s.bestAngleDeg, 0, 'f', 1)
                    .arg(s.attempts)
                    .arg(s.attempts == 1 ? "" : "s");
    return text;
}

void CurriculumPanel::setStandings(const std::vector<TaskStanding>& standings) {
    m_standings = standings;
    const auto* c = curriculum();
    const int n = c ? int(c->tasks.size()) : 0;
    m_standings.resize(size_t(n));
    {
        const QSignalBlocker block(m_tasks);
        m_tasks->clear();
        for (int i = 0; i < n; ++i) {
            auto* item = new QListWidgetItem(taskText(i), m_tasks);
            const auto& t = c->tasks[size_t(i)];
            item->setToolTip(QString::fromStdString("patient " + t.patient + (t.templatePatient.empty() ? "" : ", goal image from " + t.templatePatient) +
                                                    ", start " + t.start) +
                             QStringLiteral(", %1 s, pass within %2 mm and %3°").arg(t.timeLimitS).arg(t.pass.positionMm).arg(t.pass.angleDeg));
        }
    }
    const int next = nextTask();
    if (next >= 0) {
        QFont bold = m_tasks->item(next)->font();
        bold.setBold(true);
        m_tasks->item(next)->setFont(bold);
    }
    selectTask(next >= 0 ? next : (n > 0 ? 0 : -1));
    m_progress->setText(progressText());
    m_start->setEnabled(n > 0);
}

int CurriculumPanel::nextTask() const {
    for (size_t i = 0; i < m_standings.size(); ++i) {
        const auto& s = m_standings[i];
        if (!(assessment() ? s.passedAssessment : (s.passedPractice || s.passedAssessment))) return int(i);
    }
    return -1;
}

QString CurriculumPanel::progressText() const {
    const auto* c = curriculum();
    if (!c) return {};
    int passed = 0;
    for (const auto& s : m_standings) passed += assessment() ? s.passedAssessment : (s.passedPractice || s.passedAssessment);
    const int next = nextTask();
    return QStringLiteral("%1 of %2 tasks passed%3. Next: %4")
        .arg(passed)
        .arg(c->tasks.size())
        .arg(assessment() ? QStringLiteral(" in assessment") : QString())
        .arg(next >= 0 ? QString::fromStdString(curriculum::taskTitle(c->tasks[size_t(next)])) : QStringLiteral("none, the curriculum is complete"));
}

void CurriculumPanel::setDatabaseStatus(const QString& text, bool problem) {
    m_database->setText(text);
    m_database->setStyleSheet(problem ? "color: #c0392b" : "");
}

QString CurriculumPanel::databaseStatus() const { return m_database->text(); }

void CurriculumPanel::setRunning(bool running) {
    for (QWidget* w : std::initializer_list<QWidget*>{m_trainee, m_curriculum, m_mode, m_tasks, m_start, m_report, m_replay})
        w->setEnabled(!running);
}

TaskBar::TaskBar(QWidget* parent) : QWidget(parent) {
    setObjectName("task_bar");
    setAutoFillBackground(true);
    auto* h = barLayout(this, m_title);
    m_time = new QLabel(this);
    m_time->setMinimumWidth(90);
    m_result = new QLabel(this);
    m_result->setWordWrap(true);
    m_submit = new QPushButton(QStringLiteral("This is my view (Enter)"), this);
    m_submit->setObjectName("submit_view");
    m_giveUp = new QPushButton(QStringLiteral("Give up"), this);
    m_next = new QPushButton(QStringLiteral("Next task"), this);
    m_next->setObjectName("next_task");
    m_close = new QPushButton(QStringLiteral("Close"), this);
    for (auto* b : {m_submit, m_giveUp, m_next, m_close}) b->setFocusPolicy(Qt::NoFocus);
    h->addWidget(m_title);
    h->addWidget(m_time);
    h->addWidget(m_result, 1);
    for (auto* b : {m_submit, m_giveUp, m_next, m_close}) h->addWidget(b);
    connect(m_submit, &QPushButton::clicked, this, [this] { Q_EMIT submitRequested(); });
    connect(m_giveUp, &QPushButton::clicked, this, [this] { Q_EMIT giveUpRequested(); });
    connect(m_next, &QPushButton::clicked, this, [this] { Q_EMIT nextRequested(); });
    connect(m_close, &QPushButton::clicked, this, [this] { Q_EMIT closeRequested(); });
    hide();
}

void TaskBar::showTask(const QString& title, const QString& mode, double timeLimitS) {
    m_title->setText(QStringLiteral("%1 · %2").arg(title, mode));
    setRemaining(timeLimitS);
    m_result->clear();
    m_submit->show();
    m_submit->setEnabled(true);
    m_giveUp->show();
    m_next->hide();
    m_close->hide();
    show();
}

void TaskBar::setRemaining(double seconds) { m_time->setText(QStringLiteral("%1 left").arg(clock(seconds))); }

void TaskBar::showResult(const QString& text, bool passed, bool next) {
    m_time->clear();
    m_result->setText(text);
    m_result->setStyleSheet(passed ? "color: #1e8449" : "color: #c0392b");
    m_submit->hide();
    m_giveUp->hide();
    m_next->setVisible(next);
    m_close->show();
    show();
}

QString TaskBar::text() const { return m_title->text() + " " + m_time->text() + " " + m_result->text(); }
bool TaskBar::submitEnabled() const { return m_submit->isVisible() && m_submit->isEnabled(); }

ReplayBar::ReplayBar(QWidget* parent) : QWidget(parent) {
    setObjectName("replay_bar");
    auto* h = barLayout(this, m_title);
    m_play = new QPushButton(QStringLiteral("▶ Play"), this);
    m_play->setCheckable(true);
    m_back = new QPushButton(QStringLiteral("◀"), this);
    m_forward = new QPushButton(QStringLiteral("▶|"), this);
    m_back->setToolTip(QStringLiteral("The previous moment"));
    m_forward->setToolTip(QStringLiteral("The next moment"));
    m_timeline = new QSlider(Qt::Horizontal, this);
    m_timeline->setObjectName("replay_timeline");
    m_moment = new QLabel(this);
    m_moment->setMinimumWidth(260);
    m_close = new QPushButton(QStringLiteral("Close the replay"), this);
    auto* record = new QPushButton(QStringLiteral("Record…"), this);
    record->setToolTip(QStringLiteral("Write the replay as a video: live image, goal image and 3D view side by side"));
    for (QWidget* w : std::initializer_list<QWidget*>{m_play, m_back, m_forward, m_timeline, m_close, record}) w->setFocusPolicy(Qt::NoFocus);
    h->addWidget(m_title);
    h->addWidget(m_back);
    h->addWidget(m_play);
    h->addWidget(m_forward);
    h->addWidget(m_timeline, 1);
    h->addWidget(m_moment);
    h->addWidget(record);
    h->addWidget(m_close);
    connect(record, &QPushButton::clicked, this, [this] { Q_EMIT recordRequested(); });
    connect(m_timeline, &QSlider::valueChanged, this, [this](int v) { Q_EMIT momentChosen(v); });
    connect(m_back, &QPushButton::clicked, this, [this] { m_timeline->setValue(m_timeline->value() - 1); });
    connect(m_forward, &QPushButton::clicked, this, [this] { m_timeline->setValue(m_timeline->value() + 1); });
    connect(m_play, &QPushButton::toggled, this, [this](bool on) {
        m_play->setText(on ? QStringLiteral("⏸ Pause") : QStringLiteral("▶ Play"));
        Q_EMIT playToggled(on);
    });
    connect(m_close, &QPushButton::clicked, this, [this] { Q_EMIT closeRequested(); });
    hide();
}

void ReplayBar::start(const QString& title, int moments) {
    m_title->setText(title);
    const QSignalBlocker block(m_timeline);
    m_timeline->setRange(0, std::max(0, moments - 1));
    m_timeline->setValue(0);
    setPlaying(false);
    show();
}

void ReplayBar::setMoment(int index, const QString& text) {
    if (m_timeline->value() != index) {
        const QSignalBlocker block(m_timeline);
        m_timeline->setValue(index);
    }
    m_moment->setText(text);
}

void ReplayBar::setPlaying(bool on) {
    const QSignalBlocker block(m_play);
    m_play->setChecked(on);
    m_play->setText(on ? QStringLiteral("⏸ Pause") : QStringLiteral("▶ Play"));
}

int ReplayBar::moment() const { return m_timeline->value(); }

} // namespace teesim::ui
