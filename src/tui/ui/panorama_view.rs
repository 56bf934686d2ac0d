//! The panorama at the current step, in pixel cells, with the options and what is seen.

use crate::render::image::{contrast, shade};
use crate::render::panorama;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};

use crate::session::{Ending, PendingView};
use crate::tui::app::{App, Reveal, pano_options};
use crate::tui::keys::Intent;
use crate::tui::pano::{HalfBlocks, terminal_colour};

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
        // Whole, a cell clear of the frame: moved left rather than cut at the edge.
        let n = text.chars().count() as u16;
        if n + 1 > area.width {
            return;
        }
        let cx = (x.max(0.0) as u16).min(area.width - n - 1);
        let cy = (y.max(0.0) as u16).min(area.height - 1);
        let len = n;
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
        // A name longer than its tile is shortened at a word, never cut inside one.
        let name = super::fit_words(&l.name, max);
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

pub(super) fn draw_panorama(frame: &mut Frame, app: &App, p: &PendingView, area: Rect) {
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
    // The objects in words keep the rows they wrap to (up to three, whole): what the cells
    // are too coarse to show, a person reads there. The half view may be squashed by a fifth.
    let mut words = format!("seen here: {}", app.in_view.objects_line());
    if let Some(place) = &app.in_view.place {
        words += &format!(" — in the {place}");
    }
    let words_h = super::rows_of(&words, img.width.saturating_sub(1)).clamp(1, 3);
    let room = img.height.saturating_sub(words_h) as u32;
    // The direction taken from here, when it lies behind (outside the forward half), turns
    // the full 360° on: the step's choice is never out of the picture.
    let behind = p.taken(scene, step).is_some_and(|k| {
        p.candidates
            .get(step)
            .and_then(|c| c.get(k))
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
    // A column short of the frame, so a full row is never mistaken for a cut one.
    let below = Rect {
        width: below.width.saturating_sub(1),
        ..below
    };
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
            Ending::BestStop => "ended here: the place it scored best for STOP",
            Ending::Stopped => "the agent stopped here (red frame: it faces there)",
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
    let mut parts = vec![text];
    if step + 1 == p.path.len()
        && let Some(o) = &p.predicted_object
    {
        let name = scene
            .objects
            .iter()
            .find(|x| &x.id == o)
            .map_or(o.as_str(), |x| x.category.as_str());
        parts.push(format!("points at: {name} (outlined)"));
    }
    if app.reveal == Reveal::Shown
        && let Some(g) = &p.goal_object
    {
        parts.push(format!("goal object: {g}"));
    }
    // One row: what fits, whole, the rest left off (never cut mid-word).
    let spans = vec![Span::raw(super::fit_parts(
        &parts,
        caption.width.saturating_sub(1) as usize,
    ))];
    frame.render_widget(Paragraph::new(Line::from(spans)), caption);
}
