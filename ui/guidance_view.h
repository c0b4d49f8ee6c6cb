#pragma once
// Guidance arrows: one row per degree of freedom, an arrow whose direction and length show the
// suggested motion (an action component in [-1, 1]), labelled the way a sonographer says it.

#include <QWidget>

#include <array>

namespace teesim::ui {

class GuidanceView : public QWidget {
    Q_OBJECT
public:
    explicit GuidanceView(QWidget* parent = nullptr);
    void setGuidance(const std::array<double, 5>& action, const QString& source);
    void clear(const QString& message);
    bool hasGuidance() const { return m_valid; }
    const std::array<double, 5>& action() const { return m_action; }
    QSize sizeHint() const override { return {360, 150}; }

protected:
    void paintEvent(QPaintEvent*) override;

private:
    std::array<double, 5> m_action{};
    bool m_valid = false;
    QString m_message, m_source;
};

} // namespace teesim::ui
