#pragma once
// The curriculum side of a training session: who is training, which curriculum and mode
// (practice or assessment), the task list with each task's standing and the next task; and
// the task bar above the images while a task runs (its time left, "This is my view", the result).
// Both are views: the trainer window runs the tasks and stores the attempts.

#include "curriculum/curriculum.h"
#include "ui/trainer_controller.h"  // TaskStanding

#include <QWidget>

#include <vector>

class QComboBox;
class QLabel;
class QLineEdit;
class QListWidget;
class QPushButton;
class QSlider;

namespace teesim::ui {

class CurriculumPanel : public QWidget {
    Q_OBJECT
public:
    explicit CurriculumPanel(QWidget* parent = nullptr);

    void setCurricula(const std::vector<curriculum::Curriculum>& curricula, const QStringList& loadErrors);
    const std::vector<curriculum::Curriculum>& curricula() const { return m_curricula; }
    // The chosen curriculum (nullptr when none is loaded).
    const curriculum::Curriculum* curriculum() const;
    void setCurriculum(const QString& id);

    QString trainee() const;
    void setTrainee(const QString& name);
    void setKnownTrainees(const QStringList& names);

    bool assessment() const;
    void setAssessment(bool on);

    int selectedTask() const;  // -1 = none
    void selectTask(int index);
    // Shows the standings (one per task of the chosen curriculum) and selects the next task:
    // the first not yet passed in the chosen mode.
    void setStandings(const std::vector<TaskStanding>& standings);
    int nextTask() const;
    QString progressText() const;
    QString taskText(int index) const;  // the task list's row

    // The database's state: where progress is stored, or why it is not.
    void setDatabaseStatus(const QString& text, bool problem);
    QString databaseStatus() const;
    // A task runs: the trainee, curriculum and mode are fixed until it ends.
    void setRunning(bool running);

Q_SIGNALS:
    void startRequested(int task);
    void curriculumChanged();
    void modeChanged();
    void traineeChanged();
    void reportRequested();
    void replayRequested();

private:
    std::vector<curriculum::Curriculum> m_curricula;
    std::vector<TaskStanding> m_standings;
    QLineEdit* m_trainee = nullptr;
    QComboBox* m_curriculum = nullptr;
    QComboBox* m_mode = nullptr;
    QLabel* m_description = nullptr;
    QListWidget* m_tasks = nullptr;
    QLabel* m_progress = nullptr;
    QPushButton* m_start = nullptr;
    QLabel* m_database = nullptr;
    QLabel* m_loadErrors = nullptr;
    QPushButton* m_report = nullptr;
    QPushButton* m_replay = nullptr;
};

class TaskBar : public QWidget {
    Q_OBJECT
public:
    explicit TaskBar(QWidget* parent = nullptr);
    void showTask(const QString& title, const QString& mode, double timeLimitS);
    void setRemaining(double seconds);
    // The attempt's result; `next` offers the next task.
    void showResult(const QString& text, bool passed, bool next);
    QString text() const;
    bool submitEnabled() const;

Q_SIGNALS:
    void submitRequested();
    void giveUpRequested();
    void nextRequested();
    void closeRequested();

private:
    QLabel* m_title = nullptr;
    QLabel* m_time = nullptr;
    QLabel* m_result = nullptr;
    QPushButton* m_submit = nullptr;
    QPushButton* m_giveUp = nullptr;
    QPushButton* m_next = nullptr;
    QPushButton* m_close = nullptr;
};

// Playback of a stored attempt above the images: a timeline slider over its recorded moments,
// play/pause, single steps, and what happened at the moment shown.
class ReplayBar : public QWidget {
    Q_OBJECT
public:
    explicit ReplayBar(QWidget* parent = nullptr);
    void start(const QString& title, int moments);
    void setMoment(int index, const QString& text);
    void setPlaying(bool on);
    int moment() const;

Q_SIGNALS:
    void momentChosen(int index);
    void playToggled(bool on);
    void closeRequested();
    void recordRequested();

private:
    QLabel* m_title = nullptr;
    QSlider* m_timeline = nullptr;
    QPushButton* m_play = nullptr;
    QPushButton* m_back = nullptr;
    QPushButton* m_forward = nullptr;
    QLabel* m_moment = nullptr;
    QPushButton* m_close = nullptr;
};

} // namespace teesim::ui
