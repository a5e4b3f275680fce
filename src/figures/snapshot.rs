//! Fig. 1: a stored frame, its grains and its contact forces.

use super::panel::{csv_row, num, sig3, Collector, Out, BLACK, PAIR};
use super::plot::{Color, Content, Corner, Disk, Figure, Panel, Segment, PALETTE};
use super::tables::{Contact, Grain, Inputs};

pub(super) fn fig01_snapshot(inp: &Inputs, c: &mut Collector) {
    let stem = "fig01_snapshot";
    let Some(snap) = &inp.snapshot else {
        let names: Vec<&str> = inp.snapshot_missing.iter().map(String::as_str).collect();
        c.skip(stem, inp.missing(&names));
        return;
    };
    let walls = snap.grains.iter().filter(|g| g.wall);
    let mut r = walls
        .map(|g| g.y.abs())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    if r <= 0.0 {
        r = snap
            .grains
            .iter()
            .map(|g| g.y.abs())
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max);
    }
    if r <= 0.0 {
        r = 10.0;
    }
    // the region near the target, shrunk to the grains actually there
    let (mut xr, mut yr) = ((-2.0f64, 40.0f64), (-1.3 * r, 1.3 * r));
    let mut ext = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for g in snap.grains.iter().filter(|g| {
        g.x.is_finite() && g.y.is_finite() && g.x >= xr.0 && g.x <= xr.1 && g.y.abs() <= yr.1
    }) {
        let rr = if g.r.is_finite() { g.r.max(0.0) } else { 0.0 };
        ext = (
            ext.0.min(g.x - rr),
            ext.1.max(g.x + rr),
            ext.2.min(g.y - rr),
            ext.3.max(g.y + rr),
        );
    }
    if ext.0 < ext.1 && ext.2 < ext.3 {
        xr = (xr.0.max(ext.0 - 1.0), xr.1.min(ext.1 + 1.0));
        yr = (yr.0.max(ext.2 - 1.0), yr.1.min(ext.3 + 1.0));
    }
    let inside = |x: f64, y: f64, pad: f64| {
        x >= xr.0 - pad && x <= xr.1 + pad && y >= yr.0 - pad && y <= yr.1 + pad
    };
    let grains: Vec<&Grain> = snap
        .grains
        .iter()
        .filter(|g| inside(g.x, g.y, g.r.max(0.0)))
        .collect();
    let contacts: Vec<&Contact> = snap
        .contacts
        .iter()
        .filter(|k| inside(k.x0, k.y0, 0.0) || inside(k.x1, k.y1, 0.0))
        .collect();
    let mut forces: Vec<f64> = contacts
        .iter()
        .map(|k| k.force)
        .filter(|f| f.is_finite() && *f > 0.0)
        .collect();
    forces.sort_by(f64::total_cmp);
    let median = if forces.is_empty() {
        1.0
    } else if forces.len() % 2 == 1 {
        forces[forces.len() / 2]
    } else {
        0.5 * (forces[forces.len() / 2 - 1] + forces[forces.len() / 2])
    };
    let width = |f: f64| {
        if f.is_finite() && f > 0.0 {
            (1.5 * f / median).min(6.0)
        } else {
            0.0
        }
    };
    let large = PALETTE[0];
    let small = PALETTE[3];
    let wall = Color(130, 130, 130);
    let mut csv = String::from("panel,kind,species,x,y,r,x1,y1,force,width\n");
    let mut disks = Vec::new();
    let mut faint = Vec::new();
    for g in &grains {
        let col = if g.wall {
            wall
        } else if g.species == 1.0 {
            small
        } else {
            large
        };
        disks.push(Disk {
            x: g.x,
            y: g.y,
            r: g.r,
            color: col,
        });
        faint.push(Disk {
            x: g.x,
            y: g.y,
            r: g.r,
            color: if g.wall {
                Color(200, 200, 200)
            } else {
                Color(236, 236, 236)
            },
        });
        let kind = if g.wall { "wall" } else { "jet" };
        csv_row(
            &mut csv,
            &[
                "grains",
                kind,
                &num(g.species),
                &num(g.x),
                &num(g.y),
                &num(g.r),
                "NaN",
                "NaN",
                "NaN",
                "NaN",
            ],
        );
    }
    let mut segments = Vec::new();
    for k in &contacts {
        let w = width(k.force);
        if w > 0.0 {
            segments.push(Segment {
                x0: k.x0,
                y0: k.y0,
                x1: k.x1,
                y1: k.y1,
                width: w,
                color: BLACK,
            });
        }
        csv_row(
            &mut csv,
            &[
                "contacts",
                "contact",
                "NaN",
                &num(k.x0),
                &num(k.y0),
                "NaN",
                &num(k.x1),
                &num(k.y1),
                &num(k.force),
                &num(w),
            ],
        );
    }
    let mut left = Panel::new(
        "grains",
        "x (d)",
        "y (d)",
        Content::Scene {
            disks,
            segments: Vec::new(),
            legend: vec![
                ("jet, d".into(), large),
                ("jet, 0.8 d".into(), small),
                ("wall".into(), wall),
            ],
        },
    );
    left.x_range = Some(xr);
    left.y_range = Some(yr);
    left.legend = Some(Corner::UpperRight);
    let mut right = Panel::new(
        format!("contact forces (median |F| = {})", sig3(median)),
        "x (d)",
        "y (d)",
        Content::Scene {
            disks: faint,
            segments,
            legend: Vec::new(),
        },
    );
    right.x_range = Some(xr);
    right.y_range = Some(yr);
    c.outs.push(Out {
        stem: stem.into(),
        figure: Figure {
            width: PAIR.0,
            height: PAIR.1,
            title: Some(snap.title.clone()),
            rows: 1,
            cols: 2,
            panels: vec![left, right],
        },
        csv,
    });
}
