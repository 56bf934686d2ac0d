//! The top-down map: floors, rooms, the path walked, the frontier, the goal when revealed.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::canvas::{Canvas, Line as CLine, Rectangle};
use ratatui::widgets::{Block, Borders};

use crate::session::PendingView;
use crate::tui::app::{App, Reveal};

/// Widens the shorter side of `b` so that one metre covers as many braille dots across as
/// down in a `cols`×`rows` area (a dot is about as wide as it is tall).
fn fit_bounds(b: [f64; 4], cols: u16, rows: u16) -> [f64; 4] {
    let (w, h) = ((b[2] - b[0]).max(1.0), (b[3] - b[1]).max(1.0));
    let (dw, dh) = (2.0 * cols.max(1) as f64, 4.0 * rows.max(1) as f64);
    let (cx, cy) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
    let scale = (w / dw).max(h / dh);
    let (hw, hh) = (scale * dw / 2.0, scale * dh / 2.0);
    [cx - hw, cy - hh, cx + hw, cy + hh]
}

/// The remembered map's colour (xterm 141, a light violet): no other mark uses it.
const REMEMBERED: Color = Color::Indexed(141);

pub(super) fn draw_map(frame: &mut Frame, app: &App, p: &PendingView, area: Rect) {
    let scene = &app.world.scenes[p.scene];
    let step = app.step.min(p.path.len().saturating_sub(1));
    let here = p.path[step];
    let floor = scene.viewpoints[here].floor;
    // Named as the browser's maps and the instructions name floors.
    let level = crate::render::describe::level_name(floor);
    // Revealing changes what the map means: its title says so, even where G sits under @.
    let mut title = match app.reveal {
        Reveal::Shown => format!(" map · {level} · goal shown: G, cyan path "),
        _ => format!(" map · {level} "),
    };
    // Earlier walks (memory, the map) apart from this one: violet under the yellow walk
    // (the terminal's own blue is dark on black; this one reads on dark and light alike).
    // Where the title would be cut, the key keeps its words and the title gives way.
    if !p.remembered.is_empty() {
        title += "· violet: remembered ";
        let fits = |t: &str| t.chars().count() + 2 <= area.width as usize;
        if app.reveal != Reveal::Shown && !fits(&title) {
            let n = floor + 1;
            title = [
                format!(" {level} · violet: remembered "),
                format!(" lv {n} · violet: remembered "),
            ]
            .into_iter()
            .find(|t| fits(t))
            .unwrap_or_else(|| " violet: remembered ".to_string());
        }
    }
    let block = Block::default().borders(Borders::ALL).title(title);
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let Some((_, topdown)) = &app.topdown else {
        return;
    };
    let Some(fm) = topdown.floors.iter().find(|f| f.floor == floor) else {
        return;
    };
    let b = fit_bounds(fm.bounds, inner.width, inner.height);
    let pos = |v: usize| {
        let q = scene.viewpoints[v].position;
        (q[0], q[1])
    };
    let on_floor = |v: usize| scene.viewpoints[v].floor == floor;
    let uncertain = p.uncertain_step().map(|t| p.path[t.min(p.path.len() - 1)]);
    // The terminal cell a map point falls in, for keeping labels apart.
    // As ratatui's canvas places a printed label: over width − 1 columns, height − 1 rows.
    let cell = |x: f64, y: f64| {
        let cols = inner.width.saturating_sub(1) as f64;
        let rows = inner.height.saturating_sub(1) as f64;
        let col = ((x - b[0]) * cols / (b[2] - b[0])) as i64;
        let row = ((b[3] - y) * rows / (b[3] - b[1])) as i64;
        (col, row)
    };
    // Cells the markers take (start, end, here, the goal when shown, the frontier): no room
    // name covers them. (col, row, width)
    let mut marked: Vec<(i64, i64, i64)> = Vec::new();
    let mut mark_at = |v: usize, width: i64| {
        if on_floor(v) {
            let (x, y) = pos(v);
            let (c, r) = cell(x, y);
            marked.push((c, r, width));
        }
    };
    for v in [
        Some(p.path[0]),
        p.path.last().copied(),
        Some(here),
        uncertain,
    ]
    .into_iter()
    .flatten()
    {
        mark_at(v, 1);
    }
    if app.reveal == Reveal::Shown {
        mark_at(p.goal, 1);
    }
    if let Some((nodes, _)) = p.frontier_at(step) {
        for &v in nodes {
            mark_at(v, 3);
        }
    }
    let canvas = Canvas::default()
        .marker(Marker::Braille)
        .x_bounds([b[0], b[2]])
        .y_bounds([b[1], b[3]])
        .paint(|ctx| {
            for room in &fm.rooms {
                let r = room.rect;
                ctx.draw(&Rectangle {
                    x: r[0],
                    y: r[1],
                    width: r[2] - r[0],
                    height: r[3] - r[1],
                    color: Color::DarkGray,
                });
            }
            for e in &fm.edges {
                ctx.draw(&CLine::new(e[0][0], e[0][1], e[1][0], e[1][1], Color::Gray));
            }
            // In the house's layer: a cell the remembered map crosses turns violet and keeps
            // the walls' dots (a layer above would replace them).
            for &[a, b] in &p.remembered {
                if on_floor(a) && on_floor(b) {
                    let (a, b) = (pos(a), pos(b));
                    ctx.draw(&CLine::new(a.0, a.1, b.0, b.1, REMEMBERED));
                }
            }
            ctx.layer();
            let segment = |ctx: &mut ratatui::widgets::canvas::Context, path: &[usize], c| {
                for w in path.windows(2) {
                    if on_floor(w[0]) && on_floor(w[1]) {
                        let (a, b) = (pos(w[0]), pos(w[1]));
                        ctx.draw(&CLine::new(a.0, a.1, b.0, b.1, c));
                    }
                }
            };
            if app.reveal == Reveal::Shown {
                segment(ctx, &p.expert, Color::Cyan);
            }
            segment(ctx, &p.path[..=step], Color::Yellow);
            // Room names only where they fit inside the room, and never over a marker or
            // another name (a mangled "bedr⠤lau" reads as nothing).
            let cells_per_m = inner.width as f64 / (b[2] - b[0]).max(1e-6);
            let mut used: Vec<(i64, i64, i64)> = marked.clone();
            for room in &fm.rooms {
                let r = room.rect;
                let fits = ((r[2] - r[0]) * cells_per_m).floor() as usize;
                if fits < 4 {
                    continue;
                }
                let label: String = room.label.chars().take(fits - 1).collect();
                let (col, row) = cell(r[0] + 0.2, r[3] - 0.4);
                let len = label.chars().count() as i64;
                if used
                    .iter()
                    .any(|&(c, w, l)| w == row && col <= c + l && c <= col + len)
                {
                    continue;
                }
                used.push((col, row, len));
                ctx.print(
                    r[0] + 0.2,
                    r[3] - 0.4,
                    Span::styled(label, Style::new().fg(Color::DarkGray)),
                );
            }
            let mark =
                |ctx: &mut ratatui::widgets::canvas::Context, v: usize, s: &'static str, c| {
                    if on_floor(v) {
                        let (x, y) = pos(v);
                        ctx.print(x, y, Span::styled(s, Style::new().fg(c).bold()));
                    }
                };
            // The graph policy's options at this step: its frontier, the likelier brighter and
            // numbered as the policy line names them. A label that would overlap one
            // already written (likelier first) shrinks to its ring.
            if let Some((nodes, probs)) = p.frontier_at(step) {
                let mut order: Vec<usize> = (0..nodes.len()).collect();
                order.sort_by(|&i, &j| {
                    let q = |k: usize| probs.get(k).copied().unwrap_or(0.0);
                    q(j).total_cmp(&q(i))
                });
                let mut taken: Vec<(i64, i64, i64)> = Vec::new();
                for i in order {
                    let v = nodes[i];
                    if !on_floor(v) {
                        continue;
                    }
                    let q = probs.get(i).copied().unwrap_or(0.0);
                    let (x, y) = pos(v);
                    let (col, row) = cell(x, y);
                    let mut s = match (q >= 0.1, p.place(v)) {
                        (true, Some(k)) => format!("○{k}"),
                        _ => "○".to_string(),
                    };
                    let free = |len: i64| {
                        !taken
                            .iter()
                            .any(|&(c, r, l)| r == row && col < c + l + 1 && c < col + len + 1)
                    };
                    if !free(s.chars().count() as i64) {
                        s = "○".to_string();
                        if !free(1) {
                            continue;
                        }
                    }
                    taken.push((col, row, s.chars().count() as i64));
                    let c = if q >= 0.1 {
                        Color::LightCyan
                    } else {
                        Color::Cyan
                    };
                    ctx.print(x, y, Span::styled(s, Style::new().fg(c)));
                }
            }
            if let Some(v) = uncertain {
                mark(ctx, v, "!", Color::LightRed);
            }
            mark(ctx, p.path[0], "S", Color::Green);
            if let Some(&end) = p.path.last() {
                mark(ctx, end, "E", Color::LightBlue);
            }
            if app.reveal == Reveal::Shown {
                mark(ctx, p.goal, "G", Color::Magenta);
            }
            mark(ctx, here, "@", Color::Red);
            // The scale bar, bottom left: a round length near a fifth of the width.
            let len = crate::plot::scale_length(inner.width as f64 / 5.0 / cells_per_m);
            let label = format!("{len} m");
            let row = (b[3] - b[1]) / inner.height.max(1) as f64;
            let (x0, y0) = (b[0] + 0.5 / cells_per_m, b[1] + 0.25 * row);
            ctx.draw(&CLine::new(x0, y0, x0 + len, y0, Color::White));
            ctx.print(
                x0 + len + 1.0 / cells_per_m,
                b[1],
                Span::styled(label, Style::new().fg(Color::White)),
            );
        });
    frame.render_widget(canvas, inner);
}
