//! The recording of a Monte-Carlo campaign's ensemble statistics (`campaign.rrd`), on the
//! `sim_time` timeline:
//!
//! | entity | what |
//! |---|---|
//! | `/ensemble/{base,ee}/{attitude,position,rate,velocity}/{x,y,z}` | [mean error, ensemble +3σ, ensemble −3σ, filter +3σ, filter −3σ] about 0 (the paper's Fig. 8: ensemble vs filter) |
//! | `/consistency/nees` | [average NEES, 2.5 %, 97.5 % χ² band] |
//! | `/consistency/nis` | [average NIS, band] over the runs updated at that time |
//! | `/consistency/inside_3sigma/{base,ee}` | share of runs inside ±3σ per quantity (%) |
//! | `/consistency/inconsistent` | runs flagged inconsistent |

use crate::{RecordingError, TIMELINE, rr};
use rerun::blueprint::{Blueprint, Horizontal, Tabs, TimeSeriesView, Vertical};
use rerun::{RecordingStreamBuilder, Scalars, SeriesLines, TimeColumn};
use smsnav_evaluation::ensemble::EnsembleStep;
use smsnav_evaluation::ensemble::unit_factor;
use std::path::Path;

const BODIES: [&str; 2] = ["base", "ee"];
const QUANTITIES: [&str; 4] = ["attitude", "position", "rate", "velocity"];
const AXES: [&str; 3] = ["x", "y", "z"];

fn layout() -> Blueprint {
    let body = |b: &str| {
        Vertical::new(QUANTITIES.map(|q| {
            Horizontal::new(AXES.map(|a| {
                TimeSeriesView::new(format!("{b} {q} {a}"))
                    .with_origin(format!("/ensemble/{b}/{q}/{a}"))
                    .into()
            }))
            .into()
        }))
        .with_name(format!("{b}: ensemble vs filter 3σ"))
        .into()
    };
    let consistency = Vertical::new([
        TimeSeriesView::new("average NEES and its 95 % band")
            .with_origin("/consistency/nees")
            .into(),
        TimeSeriesView::new("average NIS and its 95 % band")
            .with_origin("/consistency/nis")
            .into(),
        TimeSeriesView::new("runs inside ±3σ (%)")
            .with_origin("/consistency/inside_3sigma")
            .into(),
        TimeSeriesView::new("runs flagged inconsistent")
            .with_origin("/consistency/inconsistent")
            .into(),
    ])
    .with_name("consistency");
    Blueprint::new(Tabs::new([body("base"), body("ee"), consistency.into()])).with_auto_views(false)
}

/// Writes `path`: the ensemble statistics of `steps` (`rad_per_grp`: the attitude units).
pub fn write(path: &Path, steps: &[EnsembleStep], rad_per_grp: f64) -> Result<(), RecordingError> {
    let rec = RecordingStreamBuilder::new("smsnav-campaign")
        .send_properties(true)
        .with_blueprint(layout())
        .save(path)
        .map_err(rr)?;
    let times: Vec<i64> = steps
        .iter()
        .map(|s| i64::try_from(s.t_ns).unwrap_or(i64::MAX))
        .collect();
    // the paper's Fig. 8 colours: ensemble red, filter black (mean error grey)
    const GREY: [u8; 3] = [150, 150, 150];
    const RED: [u8; 3] = [214, 39, 40];
    const BLACK: [u8; 3] = [20, 20, 20];
    const BLUE: [u8; 3] = [31, 119, 180];
    let send = |entity: &str,
                names: &[&str],
                colors: &[[u8; 3]],
                values: Vec<f64>|
     -> Result<(), RecordingError> {
        let mut style = SeriesLines::new().with_names(names.iter().copied());
        if !colors.is_empty() {
            style = style.with_colors(colors.iter().copied());
        }
        rec.log_static(entity, &style).map_err(rr)?;
        let width = names.len();
        let cols = Scalars::new(values)
            .columns(std::iter::repeat_n(width, times.len()))
            .map_err(rr)?;
        rec.send_columns(
            entity,
            [TimeColumn::new_duration_nanos(
                TIMELINE,
                times.iter().copied(),
            )],
            cols,
        )
        .map_err(rr)
    };
    for (b, body) in BODIES.iter().enumerate() {
        for (q, quantity) in QUANTITIES.iter().enumerate() {
            for (a, axis) in AXES.iter().enumerate() {
                let i = 12 * b + 3 * q + a;
                let k = unit_factor(i, rad_per_grp);
                let v = steps
                    .iter()
                    .flat_map(|s| {
                        let (m, e, f) = (
                            s.mean[i] * k,
                            3.0 * s.ensemble_sigma[i] * k,
                            3.0 * s.filter_sigma[i] * k,
                        );
                        [m, e, -e, f, -f]
                    })
                    .collect();
                send(
                    &format!("/ensemble/{body}/{quantity}/{axis}"),
                    &[
                        "mean error",
                        "ensemble +3σ",
                        "ensemble −3σ",
                        "filter +3σ",
                        "filter −3σ",
                    ],
                    &[GREY, RED, RED, BLACK, BLACK],
                    v,
                )?;
            }
        }
        let v = steps
            .iter()
            .flat_map(|s| {
                (0..4).map(move |q| {
                    let i0 = 12 * b + 3 * q;
                    100.0 * (i0..i0 + 3).map(|i| s.inside_3sigma[i]).sum::<f64>() / 3.0
                })
            })
            .collect();
        send(
            &format!("/consistency/inside_3sigma/{body}"),
            &QUANTITIES,
            &[],
            v,
        )?;
    }
    send(
        "/consistency/nees",
        &["average NEES", "2.5 %", "97.5 %"],
        &[BLUE, BLACK, BLACK],
        steps
            .iter()
            .flat_map(|s| [s.nees, s.nees_band[0], s.nees_band[1]])
            .collect(),
    )?;
    // NIS only where some run was updated: a column of its own times
    let upd: Vec<&EnsembleStep> = steps.iter().filter(|s| s.nis_runs > 0).collect();
    rec.log_static(
        "/consistency/nis",
        &SeriesLines::new()
            .with_names(["average NIS", "2.5 %", "97.5 %"])
            .with_colors([BLUE, BLACK, BLACK]),
    )
    .map_err(rr)?;
    rec.send_columns(
        "/consistency/nis",
        [TimeColumn::new_duration_nanos(
            TIMELINE,
            upd.iter()
                .map(|s| i64::try_from(s.t_ns).unwrap_or(i64::MAX)),
        )],
        Scalars::new(
            upd.iter()
                .flat_map(|s| [s.nis, s.nis_band[0], s.nis_band[1]]),
        )
        .columns(std::iter::repeat_n(3, upd.len()))
        .map_err(rr)?,
    )
    .map_err(rr)?;
    send(
        "/consistency/inconsistent",
        &["runs"],
        &[RED],
        steps.iter().map(|s| s.inconsistent as f64).collect(),
    )?;
    rec.flush_blocking().map_err(rr)?;
    Ok(())
}
