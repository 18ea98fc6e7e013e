//! The screen: one [`Snapshot`] drawn with ratatui. Header (mission time, both processes'
//! heartbeats), cores, sensors against the limit with the peak's history, the episode and the
//! controller's counters, α over time, and the decisions with their fate.

use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Sparkline, Table, Wrap};

use crate::state::{Fate, Process, Snapshot};

fn process_span(name: &str, p: Option<&Process>) -> Vec<Span<'static>> {
    match p {
        None => vec![Span::styled(
            format!("{name}: no heartbeat yet"),
            Style::default().fg(Color::DarkGray),
        )],
        Some(p) => {
            let colour = if p.stale {
                Color::Red
            } else if p.state.is_working() {
                Color::Green
            } else {
                Color::Yellow
            };
            vec![Span::styled(
                format!(
                    "{name}: {}{} (pid {}, beat {:.1} s ago)",
                    p.state,
                    if p.stale { " STALE" } else { "" },
                    p.pid,
                    p.age_s
                ),
                Style::default().fg(colour).add_modifier(Modifier::BOLD),
            )]
        }
    }
}

/// Draws `s` on the frame.
pub fn draw(f: &mut Frame, s: &Snapshot) {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(3),
            Constraint::Min(12),
            Constraint::Length(12),
            Constraint::Length(1),
        ])
        .split(f.area());
    header(f, rows[0], s);
    let middle = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([
            Constraint::Percentage(30),
            Constraint::Percentage(35),
            Constraint::Percentage(35),
        ])
        .split(rows[1]);
    cores(f, middle[0], s);
    sensors(f, middle[1], s);
    episode(f, middle[2], s);
    decisions(f, rows[2], s);
    f.render_widget(
        Paragraph::new("q or Ctrl-C: quit · read-only: top is one more subscriber"),
        rows[3],
    );
}

fn header(f: &mut Frame, area: Rect, s: &Snapshot) {
    let mission = s.plant.as_ref().map_or_else(
        || "waiting for the controller's telemetry…".to_owned(),
        |p| {
            format!(
                "mission {:.1} s, step {}, {}{}",
                p.mission_time_s,
                p.step,
                if p.supervised {
                    "supervised"
                } else {
                    "automatic α"
                },
                if p.guard { ", GUARD" } else { "" }
            )
        },
    );
    let mut line2 = process_span("controller", s.controller.as_ref());
    line2.push(Span::raw("   "));
    line2.extend(process_span("supervisor", s.supervisor.as_ref()));
    f.render_widget(
        Paragraph::new(vec![
            Line::from(format!("ASTREA top · prefix {} · {mission}", s.prefix)),
            Line::from(line2),
        ])
        .block(Block::default().borders(Borders::BOTTOM)),
        area,
    );
}

fn cores(f: &mut Frame, area: Rect, s: &Snapshot) {
    let rows: Vec<Row> = s
        .plant
        .iter()
        .flat_map(|p| p.cores.iter().enumerate())
        .map(|(i, c)| {
            let bar = "█".repeat(((c.freq_mhz / 2000.0) * 10.0).round().clamp(0.0, 10.0) as usize);
            Row::new(vec![
                Cell::from(format!("cpu{}", i + 1)),
                Cell::from(if c.online { "online" } else { "offline" }),
                Cell::from(if c.online {
                    format!("{:.0} MHz", c.freq_mhz)
                } else {
                    "–".to_owned()
                }),
                Cell::from(bar),
            ])
            .style(if c.online {
                Style::default()
            } else {
                Style::default().fg(Color::DarkGray)
            })
        })
        .collect();
    f.render_widget(
        Table::new(
            rows,
            [
                Constraint::Length(6),
                Constraint::Length(8),
                Constraint::Length(9),
                Constraint::Min(4),
            ],
        )
        .block(Block::default().title("cores").borders(Borders::ALL)),
        area,
    );
}

fn sensors(f: &mut Frame, area: Rect, s: &Snapshot) {
    let parts = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Min(4), Constraint::Length(5)])
        .split(area);
    let limit = s.limit_c;
    let mut lines: Vec<Line> = Vec::new();
    if let Some(p) = &s.plant {
        lines.push(Line::from(format!(
            "peak {:.1} °C{}",
            p.peak_c,
            limit.map_or_else(
                || " (limit: after the first episode)".to_owned(),
                |l| format!(" / limit {l:.1} °C, margin {:.1} K", l - p.peak_c)
            )
        )));
        for (i, t) in p.sensors_c.iter().enumerate() {
            let hot = limit.is_some_and(|l| *t >= l - 1.0);
            lines.push(Line::styled(
                format!("sensor {i}: {t:.1} °C"),
                if hot {
                    Style::default().fg(Color::Red)
                } else {
                    Style::default()
                },
            ));
        }
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::default().title("sensors").borders(Borders::ALL)),
        parts[0],
    );
    let floor = s
        .peak_history
        .iter()
        .map(|x| x.1)
        .fold(f64::INFINITY, f64::min);
    let data: Vec<u64> = s
        .peak_history
        .iter()
        .map(|x| ((x.1 - floor) * 10.0).max(0.0) as u64)
        .collect();
    f.render_widget(
        Sparkline::default()
            .block(
                Block::default()
                    .title("peak, last samples")
                    .borders(Borders::ALL),
            )
            .data(&data),
        parts[1],
    );
}

fn episode(f: &mut Frame, area: Rect, s: &Snapshot) {
    let parts = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Min(4), Constraint::Length(5)])
        .split(area);
    let mut lines: Vec<Line> = Vec::new();
    if let Some(p) = &s.plant {
        lines.push(Line::from(format!(
            "episode {} {}",
            p.episode,
            if p.cooling_down {
                "(cooling down)".to_owned()
            } else {
                format!("step {}", p.episode_step)
            }
        )));
        lines.push(Line::from(format!(
            "violations {} · guard trips {}",
            p.violations, p.guard_trips
        )));
        lines.push(Line::from(format!(
            "deadline overruns {} · period {:.2} ms, worst {:.2} ms",
            p.deadline_overruns, p.period_ms, p.worst_period_ms
        )));
        lines.push(Line::from(format!(
            "CPU {:.1} % · α {:.4} · decisions accepted {}, rejected {}",
            p.cpu_util_pct, p.alpha, p.alpha_accepted, p.alpha_rejected
        )));
    }
    if let Some(e) = &s.last_episode {
        lines.push(Line::from(format!(
            "last episode {}: {} steps, {}, peak {:.1} °C, danger {:.1} %",
            e.seq,
            e.iterations,
            if e.violated {
                "violation"
            } else {
                "no violation"
            },
            e.peak_c,
            e.danger_pct
        )));
    }
    f.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: true })
            .block(Block::default().title("episode").borders(Borders::ALL)),
        parts[0],
    );
    let data: Vec<u64> = s
        .alpha_history
        .iter()
        .map(|x| (x.1 * 1000.0).max(0.0) as u64)
        .collect();
    f.render_widget(
        Sparkline::default()
            .block(
                Block::default()
                    .title("α, last samples")
                    .borders(Borders::ALL),
            )
            .data(&data),
        parts[1],
    );
}

fn decisions(f: &mut Frame, area: Rect, s: &Snapshot) {
    let rows: Vec<Row> = s
        .decisions
        .iter()
        .rev()
        .map(|d| {
            let (fate, style) = match &d.fate {
                Fate::Pending => ("pending".to_owned(), Style::default().fg(Color::Yellow)),
                Fate::Accepted => ("accepted".to_owned(), Style::default().fg(Color::Cyan)),
                Fate::Earlier => (
                    "before top started".to_owned(),
                    Style::default().fg(Color::DarkGray),
                ),
                Fate::Applied { at_s } => (
                    format!("applied at {at_s:.0} s"),
                    Style::default().fg(Color::Green),
                ),
                Fate::Rejected { cause } => (
                    format!("rejected: {cause}"),
                    Style::default().fg(Color::Red),
                ),
            };
            Row::new(vec![
                Cell::from(d.window.to_string()),
                Cell::from(d.tool.clone()),
                Cell::from(format!("{:.3}", d.alpha)),
                Cell::from(format!("{:.0}", d.asked_at_s)),
                Cell::from(format!(
                    "{:.1}{}",
                    d.latency_s,
                    if d.late { " LATE" } else { "" }
                )),
                Cell::from(fate),
                Cell::from(d.justification.clone()),
            ])
            .style(style)
        })
        .collect();
    f.render_widget(
        Table::new(
            rows,
            [
                Constraint::Length(7),
                Constraint::Length(21),
                Constraint::Length(6),
                Constraint::Length(8),
                Constraint::Length(9),
                Constraint::Length(30),
                Constraint::Min(10),
            ],
        )
        .header(
            Row::new(vec![
                "window",
                "tool",
                "α",
                "asked s",
                "infer s",
                "fate",
                "justification",
            ])
            .style(Style::default().add_modifier(Modifier::BOLD)),
        )
        .block(
            Block::default()
                .title("α decisions (newest first)")
                .borders(Borders::ALL),
        ),
        area,
    );
}
