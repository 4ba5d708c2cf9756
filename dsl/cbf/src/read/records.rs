//! A file riskcone wrote: the program rebuilt exactly from its `#riskcone` records and the CBF
//! data, after checking that they agree (see the [crate documentation](crate)).

use super::lexer::Record;
use super::sections::{Domain, MatrixEntry, Raw};
use crate::layout::{Layout, Place};
use crate::{CbfError, Header, PsdEntry, METADATA_FORMAT};
use riskcone_dsl::cones::triangle_dim;
use riskcone_dsl::program::{
    BoundRows, Cone, ConeProgram, CscMatrix, OneHotGroup, RowOrigin, StatementInfo,
};
use riskcone_dsl::var::VariableInfo;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::f64::consts::SQRT_2;

/// Relative tolerance of the check `F'F = P` between the epigraph rows and the `P` records.
const GRAM_TOL: f64 = 1e-8;

/// A compressed-column matrix from distinct in-range triplets, keeping every entry as given
/// (explicit zeros included), so that a written matrix reads back identical.
fn exact_csc(m: usize, n: usize, mut triplets: Vec<(usize, usize, f64)>) -> CscMatrix {
    triplets.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; n + 1];
    for &(_, c, _) in &triplets {
        colptr[c + 1] += 1;
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    CscMatrix {
        m,
        n,
        colptr,
        rowval: triplets.iter().map(|t| t.0).collect(),
        nzval: triplets.iter().map(|t| t.2).collect(),
    }
}

fn decode<T: DeserializeOwned>(rec: &Record) -> Result<T, CbfError> {
    serde_json::from_str(&rec.json).map_err(|e| CbfError::Metadata {
        line: rec.line,
        message: format!("cannot decode the {} record: {e}", rec.kind),
    })
}

/// Append the record's value, which must be the next in index order.
fn push_indexed<T: DeserializeOwned>(list: &mut Vec<T>, rec: &Record) -> Result<(), CbfError> {
    if rec.index != Some(list.len()) {
        return Err(CbfError::Metadata {
            line: rec.line,
            message: format!(
                "{} record {} out of order (expected {})",
                rec.kind,
                rec.index.unwrap_or(0),
                list.len()
            ),
        });
    }
    list.push(decode(rec)?);
    Ok(())
}

/// A file riskcone wrote: the program rebuilt from its records and the CBF data.
pub(super) fn from_records(raw: &Raw) -> Result<ConeProgram, CbfError> {
    let first = &raw.records[0];
    let meta = |line: usize, message: String| CbfError::Metadata { line, message };
    if first.kind != "header" {
        return Err(meta(
            first.line,
            format!(
                "the first record must be the header, found '{}'",
                first.kind
            ),
        ));
    }
    let h: Header = decode(first)?;
    let hl = first.line;
    if h.format != METADATA_FORMAT {
        return Err(meta(
            hl,
            format!(
                "record format {} is not supported (riskcone writes {METADATA_FORMAT})",
                h.format
            ),
        ));
    }
    if h.objective_sign != 1.0 && h.objective_sign != -1.0 {
        return Err(meta(hl, "objective_sign must be 1 or -1".into()));
    }
    if (h.objective_sign < 0.0) != raw.maximize {
        return Err(meta(
            hl,
            format!(
                "objective_sign {} disagrees with OBJSENSE {}",
                h.objective_sign,
                if raw.maximize { "MAX" } else { "MIN" }
            ),
        ));
    }
    let (n, m, e) = (h.n, h.m, h.epigraph_rows);
    let has_t = e > 0;
    if h.n.checked_add(usize::from(has_t)) != Some(raw.n) {
        return Err(meta(
            hl,
            format!("n = {n} disagrees with VAR ({} variables)", raw.n),
        ));
    }
    if let Some(c) = raw.var_cones.iter().find(|c| c.domain != Domain::Free) {
        return Err(meta(
            c.line,
            "riskcone writes only free (F) variables".into(),
        ));
    }
    if let Some(s) = raw.psd_vars.first() {
        return Err(meta(s.line, "riskcone writes no PSDVAR matrices".into()));
    }
    if let Some((_, e)) = raw.obj_f.first() {
        return Err(meta(e.line, "riskcone writes no OBJFCOORD entries".into()));
    }
    if let Some((_, _, e)) = raw.f.first() {
        return Err(meta(e.line, "riskcone writes no FCOORD entries".into()));
    }
    // The header's cones must be valid and cover its m rows before any is laid out (a cone's
    // size comes from the record, which nothing has bounded yet).
    let mut rows_of_cones = 0usize;
    for (k, cone) in h.cones.iter().enumerate() {
        cone.validate()
            .map_err(|e| meta(hl, format!("header cone {k}: {e}")))?;
        rows_of_cones = rows_of_cones
            .checked_add(cone.dim())
            .ok_or_else(|| meta(hl, "the header's cone dimensions overflow".into()))?;
    }
    if rows_of_cones != m {
        return Err(meta(
            hl,
            format!("the header's cones cover {rows_of_cones} rows, not m = {m}"),
        ));
    }
    let psd_rows: usize = raw
        .psd_cons
        .iter()
        .map(|s| triangle_dim(s.n).unwrap_or(0))
        .sum();
    if raw.m.checked_add(psd_rows).and_then(|t| t.checked_sub(m)) != Some(e) {
        return Err(meta(
            hl,
            format!(
                "m = {m} plus {e} epigraph rows disagrees with CON and PSDCON ({} + {psd_rows} \
                 rows)",
                raw.m
            ),
        ));
    }
    let layout = Layout::new(&h.cones);
    let con_cones: Vec<&Cone> = h
        .cones
        .iter()
        .filter(|c| !matches!(c, Cone::PsdTriangle(_)))
        .collect();
    if raw.con_cones.len() != con_cones.len() + usize::from(has_t) {
        return Err(meta(
            hl,
            format!(
                "{} CON cones (plus {} epigraph cone) disagree with CON ({} cones)",
                con_cones.len(),
                usize::from(has_t),
                raw.con_cones.len()
            ),
        ));
    }
    for (cone, decl) in con_cones.iter().zip(&raw.con_cones) {
        let matches = match (cone, decl.domain) {
            (Cone::Zero(_), Domain::Zero)
            | (Cone::Nonnegative(_), Domain::NonNeg)
            | (Cone::SecondOrder(_), Domain::Quad)
            | (Cone::Exponential, Domain::Exp) => true,
            // The parameters as written give alpha to rounding; the header has it exactly.
            (Cone::Power(alpha), Domain::Pow(k)) => {
                let p = &raw.pow[k].0;
                let read = p[0] / (p[0] + p[1]);
                (read - alpha).abs() <= 1e-12 * alpha
            }
            _ => false,
        } && cone.dim() == decl.dim;
        if !matches {
            return Err(meta(
                decl.line,
                format!("CON cone disagrees with the header's {cone:?}"),
            ));
        }
    }
    let psd_sides: Vec<usize> = layout.psd.iter().map(|p| p.0).collect();
    let file_sides: Vec<usize> = raw.psd_cons.iter().map(|s| s.n).collect();
    if psd_sides != file_sides {
        return Err(meta(
            raw.psd_cons.first().map_or(hl, |s| s.line),
            format!(
                "PSDCON sides {file_sides:?} disagree with the header's PSD cones {psd_sides:?}"
            ),
        ));
    }
    if has_t {
        let last = raw.con_cones[con_cones.len()];
        if last.domain != Domain::RotQuad || last.dim != e {
            return Err(meta(last.line, format!("the epigraph cone must be QR {e}")));
        }
    }

    let mut statements: Vec<StatementInfo> = Vec::new();
    let mut variables: Vec<VariableInfo> = Vec::new();
    let mut bound_rows: Vec<BoundRows> = Vec::new();
    let mut rows: Vec<RowOrigin> = Vec::new();
    let mut groups: Vec<OneHotGroup> = Vec::new();
    let mut p_entries: Vec<(usize, usize, f64)> = Vec::new();
    let mut p_seen = std::collections::BTreeSet::new();
    let mut psd_exact: Vec<PsdEntry> = Vec::new();
    for rec in &raw.records[1..] {
        match rec.kind.as_str() {
            "statement" => push_indexed(&mut statements, rec)?,
            "variable" => push_indexed(&mut variables, rec)?,
            "bound_rows" => push_indexed(&mut bound_rows, rec)?,
            "row" => push_indexed(&mut rows, rec)?,
            "group" => push_indexed(&mut groups, rec)?,
            "p" => {
                push_indexed(&mut p_entries, rec)?;
                let (i, j, _) = p_entries[p_entries.len() - 1];
                if i > j || j >= n {
                    return Err(meta(
                        rec.line,
                        format!("P entry ({i}, {j}) is not in the upper triangle of {n} x {n}"),
                    ));
                }
                if !p_seen.insert((i, j)) {
                    return Err(meta(rec.line, format!("P entry ({i}, {j}) given twice")));
                }
            }
            "psd_entry" => push_indexed(&mut psd_exact, rec)?,
            other => return Err(meta(rec.line, format!("unknown record kind '{other}'"))),
        }
    }
    let counts = [
        ("statement", statements.len(), h.statements),
        ("variable", variables.len(), n),
        ("bound_rows", bound_rows.len(), h.bound_rows),
        ("row", rows.len(), m),
        ("group", groups.len(), h.groups),
        ("p", p_entries.len(), h.p_nnz),
        ("psd_entry", psd_exact.len(), h.psd_entries),
    ];
    for (kind, found, expected) in counts {
        if found != expected {
            return Err(meta(
                hl,
                format!("{found} {kind} records, the header announces {expected}"),
            ));
        }
    }
    // A P that stores only explicit zeros has no factor, hence no epigraph.
    if has_t != p_entries.iter().any(|t| t.2 != 0.0) {
        return Err(meta(
            hl,
            "an epigraph cone needs nonzero P records, and nonzero P records need an epigraph \
             cone"
                .into(),
        ));
    }

    let f = h.objective_sign;
    let mut q = vec![0.0; n];
    let mut t_in_objective = false;
    for &(j, v, line) in &raw.obj_a {
        if j < n {
            q[j] = f * v;
        } else if f * v == 1.0 {
            t_in_objective = true;
        } else {
            return Err(meta(
                line,
                format!("the epigraph variable's objective coefficient must be {f}"),
            ));
        }
    }
    if has_t && !t_in_objective {
        return Err(meta(
            hl,
            "the epigraph variable is missing from the objective".into(),
        ));
    }
    let objective_constant = f * raw.obj_b.unwrap_or(0.0);

    // CON row i < con_rows is riskcone row con_to_row[i]; the epigraph rows follow.
    let con_m = layout.con_rows;
    let mut a = Vec::new();
    let mut epigraph: Vec<Vec<(usize, f64, usize)>> = vec![Vec::new(); e];
    for &(i, j, v, line) in &raw.a {
        if i < con_m {
            if j >= n {
                return Err(meta(
                    line,
                    format!("the epigraph variable appears in row {i}, outside its cone"),
                ));
            }
            a.push((layout.con_to_row[i], j, -v));
        } else {
            epigraph[i - con_m].push((j, v, line));
        }
    }
    let mut b = vec![0.0; m];
    let mut one_seen = false;
    for &(i, v, line) in &raw.b {
        if i < con_m {
            b[layout.con_to_row[i]] = v;
        } else if i == con_m + 1 && v == 1.0 {
            one_seen = true;
        } else {
            return Err(meta(
                line,
                format!(
                    "epigraph row {i} must have constant {}",
                    if i == con_m + 1 { "1" } else { "0" }
                ),
            ));
        }
    }
    // PSDCON entries: s = svec(G) = b - A x with G = sum_j x_j H_j + D, so A = -svec(H_j) and
    // b = svec(D); the off-diagonal entries of svec are sqrt2 times the matrix entries, or
    // exactly as a psd_entry record says where that product cannot give the value written.
    let scaled = |e: &MatrixEntry| {
        if e.off_diagonal {
            e.value * SQRT_2
        } else {
            e.value
        }
    };
    let mut psd_a: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    for (i, j, en) in &raw.h {
        if *j >= n {
            return Err(meta(
                en.line,
                format!("the epigraph variable appears in PSD constraint {i}"),
            ));
        }
        psd_a.insert((layout.psd[*i].1 + en.k, *j), -scaled(en));
    }
    for (i, en) in &raw.d {
        b[layout.psd[*i].1 + en.k] = scaled(en);
    }
    for (k, entry) in psd_exact.iter().enumerate() {
        let in_psd = matches!(layout.places.get(entry.row), Some(Place::Psd { .. }));
        match entry.column {
            Some(j) if in_psd && j < n && psd_a.contains_key(&(entry.row, j)) => {
                psd_a.insert((entry.row, j), entry.value);
            }
            None if in_psd => b[entry.row] = entry.value,
            _ => {
                return Err(meta(
                    hl,
                    format!("psd_entry record {k} names no entry of a PSD cone"),
                ))
            }
        }
    }
    a.extend(psd_a.into_iter().map(|((r, j), v)| (r, j, v)));
    if has_t {
        let t_row_ok = matches!(epigraph[0].as_slice(), [(j, v, _)] if *j == n && *v == 1.0);
        if !t_row_ok || !epigraph[1].is_empty() || !one_seen {
            return Err(meta(
                raw.con_cones[con_cones.len()].line,
                format!(
                    "the epigraph rows must start (t, 1): rows {con_m} and {}",
                    con_m + 1
                ),
            ));
        }
        check_gram(&epigraph[2..], &p_entries, n, hl)?;
    }
    check_indices(&statements, &bound_rows, &groups, &rows, n, m, hl)?;

    let program = ConeProgram {
        n,
        p: exact_csc(n, n, p_entries),
        q,
        objective_constant,
        objective_sign: f,
        a: exact_csc(m, n, a),
        b,
        cones: h.cones,
        variables,
        integers: raw.ints.clone(),
        bound_rows,
        groups,
        statements,
        rows,
    };
    if let Some(&j) = program.integers.iter().find(|&&j| j >= n) {
        return Err(meta(
            hl,
            format!("the epigraph variable {j} cannot be integer"),
        ));
    }
    program
        .check()
        .map_err(|e| meta(hl, format!("the restored program is invalid: {e}")))?;
    Ok(program)
}

/// Every row, column and statement a record refers to must exist, so that users of the
/// program can index with them.
fn check_indices(
    statements: &[StatementInfo],
    bound_rows: &[BoundRows],
    groups: &[OneHotGroup],
    rows: &[RowOrigin],
    n: usize,
    m: usize,
    line: usize,
) -> Result<(), CbfError> {
    let bad = |what: String| {
        Err(CbfError::Metadata {
            line,
            message: format!("{what} out of range"),
        })
    };
    if let Some(i) = rows.iter().position(|r| r.statement >= statements.len()) {
        return bad(format!("the statement of row {i}"));
    }
    for (j, br) in bound_rows.iter().enumerate() {
        if br.lower.is_some_and(|r| r >= m) || br.upper.is_some_and(|r| r >= m) {
            return bad(format!("a bound row of variable {j}"));
        }
    }
    for (g, group) in groups.iter().enumerate() {
        let copies_fit = group.copies.is_empty()
            || (group.copies.len() == group.vars.len()
                && group
                    .copies
                    .iter()
                    .all(|c| c.len() == group.copies[0].len() && c.iter().all(|&j| j < n)));
        if group.vars.iter().any(|&v| v >= n)
            || group.rows.iter().flatten().any(|&r| r >= m)
            || group.rows.len() != group.vars.len()
            || !copies_fit
        {
            return bad(format!("a variable or row of group {g}"));
        }
    }
    Ok(())
}

/// `F'F` from the epigraph rows must equal `P` (upper triangle) to [`GRAM_TOL`] relative.
fn check_gram(
    factor: &[Vec<(usize, f64, usize)>],
    p: &[(usize, usize, f64)],
    n: usize,
    header_line: usize,
) -> Result<(), CbfError> {
    let mut gram: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    for row in factor {
        if let Some(&(j, _, line)) = row.iter().find(|e| e.0 >= n) {
            return Err(CbfError::Metadata {
                line,
                message: format!("the epigraph variable (column {j}) appears in a row of F"),
            });
        }
        // The row is sorted by column (ACOORD entries were sorted by row and column).
        for (k, &(i, vi, _)) in row.iter().enumerate() {
            for &(j, vj, _) in &row[k..] {
                *gram.entry((i, j)).or_insert(0.0) += vi * vj;
            }
        }
    }
    let mut diff: BTreeMap<(usize, usize), f64> = gram;
    let mut scale = 0.0f64;
    for &(i, j, v) in p {
        *diff.entry((i, j)).or_insert(0.0) -= v;
        scale = scale.max(v.abs());
    }
    // NaN (from an overflowing factor) counts as a disagreement.
    let worst = diff.values().fold(0.0f64, |w, d| {
        if d.is_nan() {
            f64::INFINITY
        } else {
            w.max(d.abs())
        }
    });
    if worst > GRAM_TOL * scale {
        let line = factor
            .iter()
            .flatten()
            .map(|e| e.2)
            .next()
            .unwrap_or(header_line);
        return Err(CbfError::Metadata {
            line,
            message: format!(
                "the epigraph rows F disagree with the P records (max |F'F - P| = {worst:e}); \
                 was the file edited?"
            ),
        });
    }
    Ok(())
}
