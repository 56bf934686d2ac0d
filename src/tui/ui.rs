//! Drawing the annotator from `&App`: instruction and progress, the top-down map, the
//! panorama, the step scrubber with the policy's distribution, the learning curves, the keys.

use crate::render::describe::mark_words;
use crate::render::image::{contrast, shade};
use crate::render::panorama;
use crate::session::percent;
use ratatui::Frame;
use ratatui::layout::{Alignment, Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style, Stylize};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CLine, Rectangle};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, Gauge, GraphType, LegendPosition, Paragraph, Wrap,
};

use super::app::{App, Mode, Reveal, pano_options};
use super::keys::Intent;
use super::pano::{HalfBlocks, terminal_colour};
use crate::session::{Ending, PendingView, View};

/// Below this height the charts give way to a line of figures.
pub const COMPACT_BELOW: u16 = 32;

/// Below this the screen says so instead of drawing a cramped one.
pub const MIN_WIDTH: u16 = 80;
pub const MIN_HEIGHT: u16 = 24;

pub fn draw(frame: &mut Frame, app: &App) {
    let area = frame.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let text = vec![
            Line::from("terminal too small".bold()),
            Line::from(format!(
                "{}x{}: the annotator needs at least {MIN_WIDTH}x{MIN_HEIGHT}",
                area.width, area.height
            )),
            Line::from(format!("{} quits", app.keys.label(Intent::Quit))),
        ];
        let y = area.height.saturating_sub(3) / 2;
        let r = Rect::new(area.x, area.y + y, area.width, 3.min(area.height));
        frame.render_widget(Paragraph::new(text).alignment(Alignment::Center), r);
        return;
    }
    let Some(view) = &app.view else {
        frame.render_widget(
            Paragraph::new("opening the session…").alignment(Alignment::Center),
            area,
        );
        return;
    };
    // Below 32 rows (80×24, 100×30) the charts give way to one line of figures, so the map
    // and the panorama keep room to be read; the status takes two lines where the keys
    // and the last answer do not fit on one.
    let compact = area.height < COMPACT_BELOW;
    let curves_h = match area.height {
        40.. => 11,
        _ if !compact => 6,
        _ => 1,
    };
    let status_h = if area.width < 150 { 2 } else { 1 };
    // Memory's lines go under the instruction, one row each (at most two).
    let memory = view.pending.as_ref().map_or(&[][..], |p| &p.memory[..]);
    let memory_h = memory.len().min(if compact { 1 } else { 2 }) as u16;
    // The instruction's rows: as many as it wraps to, at most three.
    let instr_h = view.pending.as_ref().map_or(3, |p| {
        let chars = "Instruction: ".len() + p.instruction.chars().count();
        (chars as u16).div_ceil(area.width.max(1)).clamp(1, 3)
    });
    let [header, gauge, instr, main, steps, curves, status] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(1),
        Constraint::Length(instr_h + 1 + memory_h),
        Constraint::Min(8),
        Constraint::Length(3),
        Constraint::Length(curves_h),
        Constraint::Length(status_h),
    ])
    .areas(area);
    draw_header(frame, app, view, header, gauge);
    match &view.pending {
        Some(p) => {
            // The words naming something in view at this step stand out (a reading aid).
            let mut text = vec!["Instruction: ".bold()];
            for (piece, marked) in mark_words(&p.instruction, &app.in_view.words) {
                text.push(match marked {
                    true => Span::styled(
                        piece,
                        Style::new()
                            .fg(Color::Cyan)
                            .add_modifier(Modifier::BOLD | Modifier::UNDERLINED),
                    ),
                    false => Span::raw(piece),
                });
            }
            let text = Line::from(text);
            let [instr, rule, remembered] = Layout::vertical([
                Constraint::Min(1),
                Constraint::Length(1),
                Constraint::Length(memory_h),
            ])
            .areas(instr);
            frame.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }), instr);
            // The rule a label answers, always in view: without it a label is a guess.
            let mut rule_text = p.rule.to_string();
            if !p.rooms_known {
                rule_text = format!("{rule_text} · {}", crate::session::ROOMS_UNKNOWN);
            }
            frame.render_widget(
                Paragraph::new(Line::styled(rule_text, Style::new().fg(Color::Gray))),
                rule,
            );
            let lines: Vec<Line> = memory
                .iter()
                .take(2)
                .map(|m| Line::styled(m.clone(), Style::new().fg(Color::Magenta)))
                .collect();
            frame.render_widget(Paragraph::new(lines), remembered);
            let [map, pano] =
                Layout::horizontal([Constraint::Percentage(38), Constraint::Percentage(62)])
                    .areas(main);
            draw_map(frame, app, p, map);
            draw_panorama(frame, app, p, pano);
            draw_steps(frame, app, p, steps);
        }
        None if view.predictor_busy => draw_predicting(frame, view, instr.union(main).union(steps)),
        None => draw_finished(frame, app, view, instr.union(main).union(steps)),
    }
    match compact {
        true => draw_figures(frame, view, curves),
        false => draw_curves(frame, app, view, curves),
    }
    draw_status(frame, app, status);
    match app.mode {
        Mode::Help { .. } => draw_help(frame, app, view, area),
        Mode::History { selected, .. } => draw_history(frame, app, view, selected, area),
        _ => {}
    }
}

fn pct(x: Option<f64>) -> String {
    percent(x, "-", " %")
}

fn draw_header(frame: &mut Frame, app: &App, view: &View, header: Rect, gauge: Rect) {
    let (done, total) = view.progress;
    // Most important first: narrow terminals cut the end.
    let mut spans = vec![" feedtta ".black().on_cyan().bold()];
    if let Some(p) = &view.pending {
        spans.push(Span::styled(
            format!(" episode {}/{total}", p.index + 1),
            Style::new().bold(),
        ));
        spans.push(Span::raw(format!(" · {} · {}", p.scan, p.episode.id)));
    }
    spans.push(Span::raw(format!(
        " · session {} · {} {} · {}",
        view.session, view.world_name, view.split, view.learner
    )));
    if app.busy() {
        spans.push(Span::raw("  "));
        spans.push(" updating… ".black().on_yellow());
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), header);
    let ratio = if total == 0 {
        1.0
    } else {
        done as f64 / total as f64
    };
    frame.render_widget(
        Gauge::default()
            .gauge_style(Style::new().fg(Color::Cyan).bg(Color::Black))
            .ratio(ratio.clamp(0.0, 1.0))
            .label(format!(
                "{done} / {total} answered · {}{}{}",
                view.pace.describe(),
                [
                    view.waiting_line(app.annotator.as_deref()),
                    view.own_line(app.annotator.as_deref())
                ]
                .into_iter()
                .flatten()
                .map(|l| format!(" · {l}"))
                .collect::<String>(),
                match &view.health {
                    Some(h) if h.frozen => format!(
                        " · alarm: gold SR fell, updates frozen ({} resumes)",
                        app.keys.label(Intent::Resume)
                    ),
                    Some(h) => h
                        .alarm_at
                        .map(|i| format!(" · alarm at episode {}", i + 1))
                        .unwrap_or_default(),
                    None => String::new(),
                }
            )),
        gauge,
    );
}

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

fn draw_map(frame: &mut Frame, app: &App, p: &PendingView, area: Rect) {
    let scene = &app.world.scenes[p.scene];
    let step = app.step.min(p.path.len().saturating_sub(1));
    let here = p.path[step];
    let floor = scene.viewpoints[here].floor;
    // Revealing changes what the map means: its title says so, even where G sits under @.
    let title = match app.reveal {
        Reveal::Shown => format!(" map · floor {} · goal shown: G, cyan path ", floor + 1),
        _ => format!(" map · floor {} ", floor + 1),
    };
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

/// The picture's letters are a few pixels across, far below a cell: the heading marks (when a
/// tile is at least five cells wide) and, in the larger forward-half view, the objects'
/// names are written over it as text at their places, in the picture's label colours.
fn draw_panorama_words(frame: &mut Frame, app: &App, image_height: u32, half: bool, area: Rect) {
    let (first, tiles) = if half { (3u32, 6u32) } else { (0, 12) };
    let cell_w = area.width as f32 / tiles as f32;
    if cell_w < 5.0 || area.height < 4 {
        return;
    }
    let opts = pano_options();
    let header = panorama::header_height(&opts) as f32;
    let rows_per_px = area.height as f32 / image_height.max(1) as f32;
    let buf = frame.buffer_mut();
    let mut taken = vec![false; area.width as usize * area.height as usize];
    let mut put = |x: f32, y: f32, text: &str, style: Style| {
        let (cx, cy) = (x.max(0.0) as u16, (y.max(0.0) as u16).min(area.height - 1));
        let len = (text.chars().count() as u16).min(area.width.saturating_sub(cx));
        let at = |i: u16| cy as usize * area.width as usize + (cx + i) as usize;
        if len == 0 || (0..len).any(|i| taken[at(i)]) {
            return;
        }
        for (i, ch) in text.chars().take(len as usize).enumerate() {
            taken[at(i as u16)] = true;
            if let Some(cell) = buf.cell_mut((area.x + cx + i as u16, area.y + cy)) {
                cell.set_char(ch).set_style(style);
            }
        }
    };
    let mid = (header / 2.0 * rows_per_px).floor();
    for col in first..first + tiles {
        let mark = panorama::heading_mark(col as i64);
        let x = (col - first) as f32 * cell_w + (cell_w - mark.len() as f32) / 2.0;
        let fg = if col == 6 { Color::Red } else { Color::White };
        put(x, mid, &mark, Style::new().fg(fg).bg(Color::Black).bold());
    }
    if !half {
        return;
    }
    let tile_h = opts.tile_height as f32;
    let max = (cell_w as usize).saturating_sub(1);
    for l in &app.pano_labels {
        if l.col < first || l.col >= first + tiles {
            continue;
        }
        let name: String = l.name.chars().take(max).collect();
        let x = ((l.col - first) as f32 + l.fx) * cell_w;
        let x = x.min((l.col - first + 1) as f32 * cell_w - name.chars().count() as f32);
        let y = (header + (l.row as f32 + l.fy) * tile_h) * rows_per_px;
        let bg = shade(l.colour, 0.6);
        let style = Style::new()
            .fg(terminal_colour(contrast(bg), app.truecolor))
            .bg(terminal_colour(bg, app.truecolor));
        put(x, y, &name, style);
    }
}

fn draw_panorama(frame: &mut Frame, app: &App, p: &PendingView, area: Rect) {
    let scene = &app.world.scenes[p.scene];
    let step = app.step.min(p.path.len().saturating_sub(1));
    let vp = p.path[step];
    let place = scene.region_of(vp).map_or("", |r| r.kind.as_str());
    let block = Block::default().borders(Borders::ALL);
    let inner = block.inner(area);
    let [img, caption] = Layout::vertical([Constraint::Min(1), Constraint::Length(1)]).areas(inner);
    // The picture keeps its aspect. When the panel is tall enough for twice the height,
    // only the half facing forward (90° either side) is drawn, twice as large.
    let (iw, ih) = app
        .pano
        .as_ref()
        .map_or((1, 1), |(_, _, i)| (i.width, i.height));
    let full_rows = (img.width as u32 * ih) / (iw * 2).max(1);
    // One line stays for the objects in words; the half view may be squashed by a fifth.
    let room = img.height.saturating_sub(1) as u32;
    // The direction taken from here, when it lies behind (outside the forward half), turns
    // the full 360° on: the step's choice is never out of the picture.
    let behind = p.taken(scene, step).is_some_and(|k| {
        crate::sim::candidates_at(scene, vp, p.headings[step])
            .get(k)
            .is_some_and(|c| c.rel_heading.abs() > std::f64::consts::FRAC_PI_2)
    });
    let half = !app.all_around && !behind && full_rows > 0 && 8 * full_rows <= 5 * room;
    let rows = if half { 2 * full_rows } else { full_rows }.clamp(1, room.max(1)) as u16;
    let mut title = format!(
        " panorama · step {}/{} · {}{}{} ",
        step + 1,
        p.path.len(),
        p.place_name(vp),
        if place.is_empty() { "" } else { " · " },
        place,
    );
    let shows = match half {
        true => format!("forward half ({}: 360°) ", app.keys.label(Intent::Around)),
        false => "360° ".to_string(),
    };
    // What the picture covers, where the frame has room for it.
    if title.chars().count() + shows.chars().count() + 2 <= area.width as usize {
        title = format!("{title}· {shows}");
    }
    frame.render_widget(block.title(title), area);
    let img_rect = Rect {
        height: rows.min(img.height),
        ..img
    };
    let crop = half.then_some((iw / 4, 3 * iw / 4));
    if let Some((_, _, image)) = &app.pano {
        frame.render_widget(
            HalfBlocks {
                image,
                truecolor: app.truecolor,
                crop,
            },
            img_rect,
        );
        draw_panorama_words(frame, app, image.height, half, img_rect);
    }
    // Below the picture, what it shows in words.
    let below = Rect {
        y: img_rect.y + img_rect.height,
        height: img.height - img_rect.height,
        ..img
    };
    let mut seen = vec![Span::styled("seen here: ", Style::new().bold())];
    for (i, (dir, names)) in app.in_view.by_direction.iter().enumerate() {
        if i > 0 {
            seen.push(Span::raw(" · "));
        }
        seen.push(Span::styled(
            format!("{dir} "),
            Style::new().fg(Color::Yellow),
        ));
        seen.push(Span::raw(names.join(", ")));
    }
    if app.in_view.by_direction.is_empty() {
        seen.push(Span::raw("no objects"));
    }
    if let Some(place) = &app.in_view.place {
        seen.push(Span::styled(
            format!(" — in the {place}"),
            Style::new().fg(Color::DarkGray),
        ));
    }
    frame.render_widget(
        Paragraph::new(Line::from(seen)).wrap(Wrap { trim: true }),
        below,
    );
    let scene = &app.world.scenes[p.scene];
    // The markers read the places' numbers (the map's and the policy line's).
    let labels = p.marker_labels(scene, step);
    let marker = |k: usize| {
        labels
            .get(k)
            .cloned()
            .unwrap_or_else(|| (k + 1).to_string())
    };
    let text = match p.steps.get(step) {
        _ if step + 1 == p.path.len() => match p.ending() {
            Ending::BestStop => {
                "the episode ended here: the visited viewpoint it scored best for STOP"
            }
            Ending::Stopped => "the agent stopped here (red frame: where it faces)",
            Ending::External => "end of the trajectory: where the agent stopped",
            Ending::StepLimit => "end of the trajectory (step limit)",
        }
        .to_string(),
        _ if !p.frontiers.is_empty() => match p.taken(scene, step) {
            None => {
                "the episode ended here: the visited viewpoint it scored best for STOP".to_string()
            }
            Some(k) => format!("ringed marker {}: the next hop of its route", marker(k)),
        },
        Some(s) => format!(
            "ringed marker {}: the direction it took (p {:.2})",
            marker(s.action),
            s.probs.get(s.action).copied().unwrap_or(0.0)
        ),
        None => String::new(),
    };
    let mut spans = vec![Span::raw(text)];
    if step + 1 == p.path.len()
        && let Some(o) = &p.predicted_object
    {
        let name = scene
            .objects
            .iter()
            .find(|x| &x.id == o)
            .map_or(o.as_str(), |x| x.category.as_str());
        spans.push(Span::raw(format!(" · grounded: {name}")));
    }
    if app.reveal == Reveal::Shown
        && let Some(g) = &p.goal_object
    {
        spans.push(Span::styled(
            format!(" · goal object: {g}"),
            Style::new().fg(Color::Magenta),
        ));
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), caption);
}

fn draw_steps(frame: &mut Frame, app: &App, p: &PendingView, area: Rect) {
    let n = p.path.len();
    let step = app.step.min(n.saturating_sub(1));
    let uncertain = p.uncertain_step();
    let mut scrub = vec![Span::raw(format!("step {:>2}/{n:<2} ", step + 1))];
    for t in 0..n {
        let (sym, style) = if t == step {
            ("◉", Style::new().fg(Color::Red).bold())
        } else if Some(t) == uncertain {
            ("!", Style::new().fg(Color::LightRed))
        } else if t < step {
            ("●", Style::new().fg(Color::Yellow))
        } else {
            ("·", Style::new().fg(Color::Gray))
        };
        scrub.push(Span::styled(sym, style));
    }
    if let Some(u) = uncertain {
        scrub.push(Span::raw(format!(
            "   uncertainty zone (highest entropy): step {} H {:.2}",
            u + 1,
            p.decision_at(u).map_or(0.0, |d| p.steps[d].entropy)
        )));
    }
    if app.playing() {
        scrub.push(Span::styled("   ▶ playing", Style::new().fg(Color::Green)));
    }
    let frontier = p.frontier_at(step);
    let dist = match p.decision_at(step).map(|d| &p.steps[d]) {
        Some(s) if frontier.is_some() => {
            // The graph policy: its options are the map's frontier, drawn on the map; here
            // the most probable few.
            let scene = &app.world.scenes[p.scene];
            let nodes = frontier.map_or(&[][..], |(f, _)| f);
            let mut order: Vec<usize> = (0..s.probs.len()).collect();
            order.sort_by(|&a, &b| s.probs[b].total_cmp(&s.probs[a]));
            let mut spans = vec![Span::raw(format!(
                "policy over {} frontier nodes + STOP (H {:.2} nats): ",
                nodes.len(),
                s.entropy
            ))];
            for &i in order.iter().take(4) {
                // The ring and number the map draws it with, and its room when known.
                let name = match (nodes.get(i), nodes.get(i).and_then(|&v| p.place(v))) {
                    (Some(&v), Some(k)) => match scene.region_of(v) {
                        Some(r) => format!("○{k} {}", r.kind),
                        None => format!("○{k}"),
                    },
                    _ => "STOP".to_string(),
                };
                let style = if i == s.action {
                    Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD)
                } else {
                    Style::new()
                };
                spans.push(Span::styled(format!("{name} {:.2}  ", s.probs[i]), style));
            }
            Line::from(spans)
        }
        Some(s) => {
            let scene = &app.world.scenes[p.scene];
            let here = p.path[step];
            let pano = crate::sim::candidates_at(scene, here, p.headings[step]);
            let mut spans = vec![Span::raw(format!("policy (H {:.2} nats): ", s.entropy))];
            for (i, &q) in s.probs.iter().enumerate() {
                let name = if i + 1 == s.probs.len() {
                    "STOP".to_string()
                } else {
                    // The place's number, and its room where the world names rooms.
                    let c = pano.get(i);
                    let k = c
                        .and_then(|c| p.place(c.viewpoint))
                        .map_or("?".to_string(), |k| k.to_string());
                    match c.and_then(|c| scene.region_of(c.viewpoint)) {
                        Some(r) => format!("{k} {}", r.kind),
                        None => k,
                    }
                };
                let bar = "█".repeat((q * 8.0).round() as usize);
                let style = if i == s.action {
                    Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD)
                } else {
                    Style::new()
                };
                spans.push(Span::styled(format!("{name} {q:.2}"), style));
                spans.push(Span::styled(format!("{bar:<1} "), style.fg(Color::Cyan)));
            }
            Line::from(spans)
        }
        // Another agent's trajectory (an external session) carries no distributions.
        None if p.steps.is_empty() => {
            Line::from("another agent's trajectory: its action probabilities are not known")
        }
        None if !p.frontiers.is_empty() && step + 1 < n => {
            Line::from("walking the known route to the node the policy chose")
        }
        None => Line::from("no decision at this position (step limit reached)"),
    };
    let mut keys = vec![Span::styled(
        format!(
            "{}/{} step  {} play  {} reveal goal  {} predictor's guess  —  judge: did the agent follow the instruction?",
            app.keys.label(Intent::Prev),
            app.keys.label(Intent::Next),
            app.keys.label(Intent::Play),
            app.keys.label(Intent::Reveal),
            app.keys.label(Intent::Guess),
        ),
        Style::new().fg(Color::DarkGray),
    )];
    if app.show_guess {
        let guess = p
            .guess
            .map_or("none for another agent's episodes".into(), |g| {
                format!("{:.0} % success", 100.0 * g)
            });
        keys.insert(
            0,
            Span::styled(
                format!("predictor's guess: {guess}  "),
                Style::new().fg(Color::Cyan).bold(),
            ),
        );
    }
    let keys = Line::from(keys);
    frame.render_widget(
        Paragraph::new(vec![Line::from(scrub), dist, keys]).wrap(Wrap { trim: false }),
        area,
    );
}

/// While the predictor answers the episodes it was not asked about, in slices between
/// requests: the count moves, and the next episode for a person comes when it is done.
fn draw_predicting(frame: &mut Frame, view: &View, area: Rect) {
    let (done, total) = view.progress;
    let text = vec![
        Line::from(""),
        Line::from("The predictor is answering the episodes it was not asked about.".bold()),
        Line::from(format!(
            "{done} of {total} answered; your next episode comes when it is done."
        )),
    ];
    frame.render_widget(
        Paragraph::new(text).alignment(Alignment::Center).block(
            Block::default()
                .borders(Borders::ALL)
                .title(" predictor at work "),
        ),
        area,
    );
}

fn draw_finished(frame: &mut Frame, app: &App, view: &View, area: Rect) {
    let (done, total) = view.progress;
    let text = vec![
        Line::from(""),
        Line::from(format!("All {total} episodes of the session are answered ({done}).").bold()),
        Line::from(format!(
            "Labels given: {}; success by your labels {}; by ground truth {} (base policy {}).",
            view.labelled,
            pct(view.feedback_sr),
            pct(view.ground_truth_sr),
            pct(view.base_sr)
        )),
        Line::from(format!(
            "{} undoes the last answer; {} quits. `feedtta session show {}` prints the full summary.",
            app.keys.label(Intent::Undo),
            app.keys.label(Intent::Quit),
            view.session
        )),
    ];
    frame.render_widget(
        Paragraph::new(text)
            .alignment(Alignment::Center)
            .block(Block::default().borders(Borders::ALL).title(" finished ")),
        area,
    );
}

/// One point draws no line: a series with one answer shows as a dot, never blank.
fn graph_type(d: &[(f64, f64)]) -> GraphType {
    match d.len() {
        1 => GraphType::Scatter,
        _ => GraphType::Line,
    }
}

/// A curve of the SR chart, named with its latest value.
fn curve<'d>(what: &str, colour: Color, d: &'d [(f64, f64)]) -> Dataset<'d> {
    let name = match d.last() {
        Some((_, y)) => format!("{what} {y:.1}"),
        None => what.to_string(),
    };
    Dataset::default()
        .name(name)
        .marker(Marker::Braille)
        .graph_type(graph_type(d))
        .style(Style::new().fg(colour))
        .data(d)
}

/// Okabe–Ito colours, readable with the common colour-vision deficiencies (the 256-colour
/// palette's nearest where the terminal has no 24-bit colour).
#[derive(Clone, Copy)]
enum Series {
    Labels,
    Truth,
    Base,
    Predictor,
    Weights,
    Gold,
}

fn colour(s: Series, truecolor: bool) -> Color {
    let (rgb, indexed) = match s {
        Series::Labels => ([0xe6, 0x9f, 0x00], 214),
        Series::Truth => ([0x56, 0xb4, 0xe9], 74),
        Series::Base => ([0x99, 0x99, 0x99], 246),
        Series::Predictor => ([0xd5, 0x5e, 0x00], 166),
        Series::Weights => ([0xcc, 0x79, 0xa7], 175),
        Series::Gold => ([0xcc, 0x9a, 0x06], 178),
    };
    match truecolor {
        true => Color::Rgb(rgb[0], rgb[1], rgb[2]),
        false => Color::Indexed(indexed),
    }
}

/// The compact screen's figures in one line, where the charts do not fit.
fn draw_figures(frame: &mut Frame, view: &View, area: Rect) {
    let mut parts = vec![
        format!("labels {}", view.labelled),
        format!("SR by your labels {}", pct(view.feedback_sr)),
    ];
    parts.push(match view.truth_hidden {
        true => "SR by ground truth at the end".to_string(),
        false => format!(
            "SR (gt) {} (base {})",
            pct(view.ground_truth_sr),
            pct(view.base_sr)
        ),
    });
    let change = view.curves.weight_change();
    parts.push(format!("weights {}", change.latest()));
    if let Some(a) = &view.last_answer {
        parts.push(format!("learner: {}", a.effect()));
    }
    frame.render_widget(
        Paragraph::new(Line::styled(
            parts.join(" · "),
            Style::new().fg(Color::Gray),
        )),
        area,
    );
}

fn draw_curves(frame: &mut Frame, app: &App, view: &View, area: Rect) {
    let tc = app.truecolor;
    let [sr, l1, stats] = Layout::horizontal([
        Constraint::Percentage(45),
        Constraint::Percentage(30),
        Constraint::Percentage(25),
    ])
    .areas(area);
    let c = &view.curves;
    let n = c.curves.weight_l1.len();
    // (answer number, value), skipping answers without one.
    let points = |v: &mut dyn Iterator<Item = Option<f64>>| -> Vec<(f64, f64)> {
        v.enumerate()
            .filter_map(|(i, y)| y.map(|y| ((i + 1) as f64, y)))
            .collect()
    };
    let fb = points(&mut c.curves.cumulative_feedback_sr.iter().copied());
    let truth = points(&mut c.curves.cumulative_sr.iter().map(|&y| Some(y)));
    let base = points(&mut c.curves.cumulative_base_sr.iter().map(|&y| Some(y)));
    let by_predictor = points(&mut c.cumulative_predictor_sr.iter().copied());
    let x_max = (n.max(2)) as f64;
    let x_axis = Axis::default()
        .bounds([1.0, x_max])
        .labels(["1".to_string(), format!("{}", n.max(2))]);
    // Labels, truth and base share braille cells where they agree; the legend tells them
    // apart, and each name carries its latest value (the curve's reading in words).
    let line = |what: &str, which: Series, d| curve(what, colour(which, tc), d);
    let mut series = vec![line("SR by feedback", Series::Labels, &fb)];
    if !view.truth_hidden {
        series.push(line("SR by ground truth", Series::Truth, &truth));
        series.push(line("base SR (gt)", Series::Base, &base));
    }
    if !by_predictor.is_empty() {
        series.push(line("SR by predictor", Series::Predictor, &by_predictor));
    }
    // The plasticity signal, with gold episodes: gold SR over the alarm's window.
    let gold = points(&mut c.gold_sr.iter().copied());
    if !gold.is_empty() {
        series.push(line("gold SR (window)", Series::Gold, &gold));
    }
    let chart = Chart::new(series)
        .legend_position(Some(LegendPosition::TopLeft))
        .hidden_legend_constraints((Constraint::Percentage(100), Constraint::Percentage(100)))
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(" cumulative success rate (%) "),
        )
        .x_axis(x_axis.clone())
        .y_axis(
            Axis::default()
                .bounds([0.0, 100.0])
                .labels(["0", "50", "100"]),
        );
    frame.render_widget(chart, sr);
    let change = c.weight_change();
    let delta: Vec<(f64, f64)> = change
        .values
        .iter()
        .enumerate()
        .map(|(i, &y)| ((i + 1) as f64, y))
        .collect();
    let (lo, hi) = change.axis;
    let l1_chart = Chart::new(vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(graph_type(&delta))
            .style(Style::new().fg(colour(Series::Weights, tc)))
            .data(&delta),
    ])
    .block(Block::default().borders(Borders::ALL).title(format!(
        " weight L1 − {}: {} ",
        if change.from_start { "start" } else { "first" },
        change.latest()
    )))
    .x_axis(x_axis)
    .y_axis(
        Axis::default()
            .bounds([lo, hi])
            // The middle label is the midpoint's value, not 0, which can lie anywhere (or
            // outside) between the bounds.
            .labels(crate::plot::even_labels(lo, hi, change.decimals)),
    );
    frame.render_widget(l1_chart, l1);
    let text = vec![
        Line::from(match view.predicted {
            0 => format!("labels    {}", view.labelled),
            n => format!("labels    {} (+{n} by predictor)", view.labelled),
        }),
        Line::from(format!("SR (fb)   {}", pct(view.feedback_sr))),
        Line::from(match view.truth_hidden {
            true => "SR (gt)   at the end".to_string(),
            false => format!("SR (gt)   {}", pct(view.ground_truth_sr)),
        }),
        Line::from(match view.truth_hidden {
            true => "base SR   at the end".to_string(),
            false => format!("base SR   {}", pct(view.base_sr)),
        }),
        Line::from(format!(
            "update    {}",
            view.last_update_us
                .map_or("-".into(), |u| format!("{u:.0} µs"))
        )),
        // What the learner did with the last answer (the chart has the change since the start).
        Line::from(match &view.last_answer {
            Some(a) => format!("learner   {}", a.effect_short()),
            None => "learner   -".to_string(),
        }),
    ];
    frame.render_widget(
        Paragraph::new(text).block(Block::default().borders(Borders::ALL).title(" so far ")),
        stats,
    );
}

/// The status line's key spans (six keys, each a key and its name).
const KEY_SPANS: usize = 12;

fn draw_status(frame: &mut Frame, app: &App, area: Rect) {
    let k = |i: Intent| app.keys.label(i);
    let mut spans = vec![
        format!(" {} ", k(Intent::Success)).black().on_green(),
        Span::raw(" success "),
        format!(" {} ", k(Intent::Fail)).black().on_red(),
        Span::raw(" fail "),
        format!(" {} ", k(Intent::Skip)).black().on_gray(),
        Span::raw(" skip "),
        format!(" {} ", k(Intent::Undo)).black().on_gray(),
        Span::raw(" undo "),
        format!(" {} ", k(Intent::Help)).black().on_gray(),
        Span::raw(" help "),
        format!(" {} ", k(Intent::Quit)).black().on_gray(),
        Span::raw(" quit "),
    ];
    if let Some(m) = &app.message {
        spans.push(Span::styled(
            format!("  {m}"),
            Style::new().fg(Color::LightRed),
        ));
    } else if let Some(view) = &app.view {
        // After an answer, what the predictor had guessed (never before, unless asked).
        let text = match (&view.last_answer, &view.last_event) {
            (Some(a), _) => Some(a.describe(app.annotator.as_deref())),
            (None, e) => e.clone(),
        };
        if let Some(t) = text {
            spans.push(Span::styled(
                format!("  {t}"),
                Style::new().fg(Color::DarkGray),
            ));
        }
    }
    // Two rows: the keys, then what happened (never cut mid-sentence by the keys).
    let lines = match (area.height >= 2, spans.len() > KEY_SPANS) {
        (true, true) => {
            let said = spans.split_off(KEY_SPANS);
            let said: Vec<Span> = said
                .into_iter()
                .map(|s| Span::styled(s.content.trim_start().to_string(), s.style))
                .collect();
            vec![Line::from(spans), Line::from(said)]
        }
        _ => vec![Line::from(spans)],
    };
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), area);
}

/// The answers so far, the chosen one highlighted, scrolled to keep it in view.
fn draw_history(frame: &mut Frame, app: &App, view: &View, selected: usize, area: Rect) {
    let w = 76.min(area.width);
    // The answers, a blank line and the two lines of keys, in the frame.
    let h = (view.history.len() as u16 + 5)
        .clamp(8, 20)
        .min(area.height);
    let r = Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    );
    let rows = h.saturating_sub(4) as usize;
    let first = (selected + 1).saturating_sub(rows);
    let mut lines: Vec<Line> = view
        .history
        .iter()
        .enumerate()
        .skip(first)
        .take(rows)
        .map(|(i, e)| {
            let style = match (i == selected, e.auto) {
                (true, _) => Style::new().black().on_cyan(),
                (false, true) => Style::new().fg(Color::DarkGray),
                (false, false) => Style::new(),
            };
            Line::styled(format!(" {} ", e.describe()), style)
        })
        .collect();
    lines.push(Line::from(""));
    lines.push(Line::styled(
        format!(
            "↑/↓ choose · {} success · {} fail · {} skip: change it (later answers are applied again) · any other key closes",
            app.keys.label(Intent::Success),
            app.keys.label(Intent::Fail),
            app.keys.label(Intent::Skip)
        ),
        Style::new().fg(Color::Gray),
    ));
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines).wrap(Wrap { trim: false }).block(
            Block::default()
                .borders(Borders::ALL)
                .title(format!(" history: {} answers ", view.history.len())),
        ),
        r,
    );
}

fn draw_help(frame: &mut Frame, app: &App, view: &View, area: Rect) {
    let w = 76.min(area.width);
    let h = 25.min(area.height);
    let r = Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    );
    let mut lines = vec![Line::from(
        "Watch the episode, then say whether the agent did what the instruction asked.",
    )];
    lines.push(Line::from(""));
    for i in Intent::ALL {
        lines.push(Line::from(vec![
            Span::styled(format!("{:>12}  ", app.keys.label(i)), Style::new().bold()),
            Span::raw(i.describe()),
        ]));
    }
    lines.push(Line::from(""));
    lines.push(Line::from(format!(
        "Keys are remapped in {}",
        app.keys.path.display()
    )));
    lines.push(Line::from(format!(
        "Every label is saved before the next episode shows. Resume: feedtta annotate --session {}",
        view.session
    )));
    lines.push(Line::from("Any key closes this help."));
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines)
            .wrap(Wrap { trim: false })
            .block(Block::default().borders(Borders::ALL).title(" help ")),
        r,
    );
}
