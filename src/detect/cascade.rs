//! OpenCV cascade classifiers read from their XML files.
//!
//! Two file layouts exist. The current one (`<cascade>`, written by
//! `opencv_traincascade` and shipped by OpenCV 3 and later for every cascade) holds
//! stages of weak trees as flat number lists: `internalNodes` is `left right feature
//! threshold` per node (for LBP, `left right feature` and eight 32-bit category masks),
//! `leafValues` the leaves; child indices `<= 0` point at leaf `-index`. The old one
//! (`type_id="opencv-haar-classifier"`, OpenCV 1.x) nests each tree's nodes with their
//! features and names leaves `left_val` / `right_val`; it is translated into the same
//! tables exactly as OpenCV's own converter does, so both run through one evaluator.
//!
//! As in OpenCV, each stage threshold is lowered by `1e-5` when read.

use std::path::{Path, PathBuf};

/// The largest cascade file read: OpenCV's largest (`frontalface_alt_tree`) is 2.6 MB.
pub const MAX_CASCADE_BYTES: u64 = 32 << 20;
/// XML nodes a cascade may have (`frontalface_alt_tree` has about 0.25 million), so that a
/// file of deeply nested tags is refused without building a tree of tens of millions.
pub const MAX_CASCADE_NODES: u32 = 1_000_000;

/// Why a cascade file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum CascadeError {
    #[error("{path}: cannot read the cascade: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Format {
        path: PathBuf,
        line: u32,
        message: String,
    },
    #[error("cascade `{name}` not found (looked for {tried}); install Debian's opencv-data or pass a path")]
    NotFound { name: String, tried: String },
}

/// The kind of features a cascade tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeatureType {
    Haar,
    Lbp,
}

/// An axis-aligned rectangle in window pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WinRect {
    pub x: i32,
    pub y: i32,
    pub w: i32,
    pub h: i32,
}

/// A Haar-like feature: up to three weighted rectangle sums (upright or rotated 45°).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HaarFeature {
    pub rects: [(WinRect, f32); 3],
    pub tilted: bool,
}

/// One split of a weak tree. `left` / `right` `> 0` index the tree's next node, `<= 0`
/// the leaf `-index`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Node {
    pub feature: u32,
    pub threshold: f32,
    pub left: i32,
    pub right: i32,
}

/// A weak classifier: `node_count` nodes from `first_node`, `node_count + 1` leaves from
/// `first_leaf`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeakTree {
    pub first_node: u32,
    pub node_count: u32,
    pub first_leaf: u32,
}

/// A weak tree of two splits, a root and one child (as in `alt2`), with its leaves read
/// out: the root's own leaf on one side, the child's two on the other.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoSplit {
    pub root: Node,
    pub child: Node,
    /// Which way from the root leads to the child.
    pub child_on_left: bool,
    pub root_leaf: f32,
    pub child_left: f32,
    pub child_right: f32,
}

/// A boosted stage: the sum of its trees' leaves must reach `threshold`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    pub first_tree: u32,
    pub tree_count: u32,
    pub threshold: f32,
}

/// A whole cascade as OpenCV holds it after loading.
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade {
    pub feature_type: FeatureType,
    /// Training window (width, height).
    pub window: (u32, u32),
    pub stages: Vec<Stage>,
    pub trees: Vec<WeakTree>,
    pub nodes: Vec<Node>,
    pub leaves: Vec<f32>,
    /// LBP only: eight category masks per node, in node order.
    pub subsets: Vec<i32>,
    pub haar_features: Vec<HaarFeature>,
    /// LBP only: the block rectangle of each feature (a 3×3 grid of such blocks).
    pub lbp_features: Vec<WinRect>,
}

/// The cascades `--cascade NAME` knows, as Debian's `opencv-data` installs them.
pub const NAMED_CASCADES: [(&str, &str); 5] = [
    ("alt", "haarcascades/haarcascade_frontalface_alt.xml"),
    ("alt2", "haarcascades/haarcascade_frontalface_alt2.xml"),
    (
        "alt_tree",
        "haarcascades/haarcascade_frontalface_alt_tree.xml",
    ),
    (
        "default",
        "haarcascades/haarcascade_frontalface_default.xml",
    ),
    ("lbp", "lbpcascades/lbpcascade_frontalface_improved.xml"),
];

const SYSTEM_DIRS: [&str; 3] = [
    "/usr/share/opencv4",
    "/usr/share/opencv",
    "/usr/local/share/opencv4",
];

impl Cascade {
    /// Finds a cascade by short name (`alt`, `alt2`, `alt_tree`, `default`, `lbp`) in the
    /// system's OpenCV data folders, or takes `name_or_path` as a file path.
    pub fn locate(name_or_path: &str) -> Result<PathBuf, CascadeError> {
        let Some((_, rel)) = NAMED_CASCADES.iter().find(|(n, _)| *n == name_or_path) else {
            return Ok(PathBuf::from(name_or_path));
        };
        let candidates: Vec<PathBuf> = SYSTEM_DIRS.iter().map(|d| Path::new(d).join(rel)).collect();
        candidates
            .iter()
            .find(|p| p.is_file())
            .cloned()
            .ok_or_else(|| CascadeError::NotFound {
                name: name_or_path.to_string(),
                tried: candidates
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Loads a cascade by name or path (see [`Cascade::locate`]).
    pub fn load(name_or_path: &str) -> Result<Cascade, CascadeError> {
        let path = Self::locate(name_or_path)?;
        let text = crate::fileio::read_text(&path, MAX_CASCADE_BYTES).map_err(|source| {
            CascadeError::Io {
                path: path.clone(),
                source,
            }
        })?;
        Self::parse(&text, &path)
    }

    /// Parses cascade XML in either layout; `path` is used in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Cascade, CascadeError> {
        let options = roxmltree::ParsingOptions {
            allow_dtd: false,
            nodes_limit: MAX_CASCADE_NODES,
            ..Default::default()
        };
        let doc = roxmltree::Document::parse_with_options(text, options).map_err(|e| {
            CascadeError::Format {
                path: path.to_path_buf(),
                line: e.pos().row,
                message: format!("not well-formed XML: {e}"),
            }
        })?;
        let p = Parser { doc: &doc, path };
        let root = doc.root_element();
        if root.tag_name().name() != "opencv_storage" {
            return Err(p.err(root, "the root element is not <opencv_storage>"));
        }
        let top = p
            .elements(root)
            .next()
            .ok_or_else(|| p.err(root, "<opencv_storage> is empty"))?;
        let cascade = if top.tag_name().name() == "cascade" {
            p.new_format(top)?
        } else if top.attribute("type_id") == Some("opencv-haar-classifier")
            || p.child(top, "stages").is_some() && p.child(top, "size").is_some()
        {
            p.old_format(top)?
        } else {
            return Err(p.err(top, "neither a <cascade> nor an opencv-haar-classifier"));
        };
        cascade.validate().map_err(|m| p.err(top, &m))?;
        Ok(cascade)
    }

    /// Checks every index so that evaluation can never read out of bounds.
    fn validate(&self) -> Result<(), String> {
        let (w, h) = (self.window.0 as i32, self.window.1 as i32);
        if w < 3 || h < 3 || w > 1024 || h > 1024 {
            return Err(format!("window size {w}x{h} is out of range"));
        }
        if self.stages.is_empty() {
            return Err("the cascade has no stages".into());
        }
        let n_features = match self.feature_type {
            FeatureType::Haar => self.haar_features.len(),
            FeatureType::Lbp => self.lbp_features.len(),
        };
        for (i, s) in self.stages.iter().enumerate() {
            if s.tree_count == 0 || (s.first_tree + s.tree_count) as usize > self.trees.len() {
                return Err(format!("stage {i} has no trees or points past them"));
            }
        }
        for (i, t) in self.trees.iter().enumerate() {
            if t.node_count == 0
                || (t.first_node + t.node_count) as usize > self.nodes.len()
                || (t.first_leaf + t.node_count + 1) as usize > self.leaves.len()
            {
                return Err(format!("weak tree {i} points past the node or leaf lists"));
            }
            for k in 0..t.node_count {
                let n = &self.nodes[(t.first_node + k) as usize];
                if n.feature as usize >= n_features {
                    return Err(format!(
                        "weak tree {i} uses feature {} of {n_features}",
                        n.feature
                    ));
                }
                for child in [n.left, n.right] {
                    if child > 0 && child as u32 >= t.node_count
                        || child <= 0 && (-child) as u32 > t.node_count
                    {
                        return Err(format!(
                            "weak tree {i} has a child index {child} out of range"
                        ));
                    }
                    if child > 0 && child as u32 <= k {
                        return Err(format!(
                            "weak tree {i} has a node pointing backwards (a loop)"
                        ));
                    }
                }
                if !n.threshold.is_finite() {
                    return Err(format!("weak tree {i} has a threshold that is not finite"));
                }
            }
        }
        if self.leaves.iter().any(|l| !l.is_finite())
            || self.stages.iter().any(|s| !s.threshold.is_finite())
        {
            return Err("a leaf or stage threshold is not finite".into());
        }
        if self.feature_type == FeatureType::Lbp && self.subsets.len() != self.nodes.len() * 8 {
            return Err("an LBP node lacks its eight category masks".into());
        }
        let inside = |r: &WinRect| {
            r.w >= 0 && r.h >= 0 && r.x >= 0 && r.y >= 0 && r.x + r.w <= w && r.y + r.h <= h
        };
        // Every rectangle, weight 0 or not: evaluation reads all of them.
        for (i, f) in self.haar_features.iter().enumerate() {
            for (r, wgt) in &f.rects {
                let ok = if f.tilted {
                    // A rotated rectangle spans x - h .. x + w and y .. y + w + h.
                    r.w >= 0
                        && r.h >= 0
                        && r.x - r.h >= 0
                        && r.x + r.w <= w
                        && r.y >= 0
                        && r.y + r.w + r.h <= h
                } else {
                    inside(r)
                };
                if !ok || !wgt.is_finite() {
                    return Err(format!(
                        "feature {i} has a rectangle outside the {w}x{h} window"
                    ));
                }
            }
        }
        for (i, r) in self.lbp_features.iter().enumerate() {
            if !(r.w > 0
                && r.h > 0
                && r.x >= 0
                && r.y >= 0
                && r.x + 3 * r.w <= w
                && r.y + 3 * r.h <= h)
            {
                return Err(format!(
                    "LBP feature {i} reaches outside the {w}x{h} window"
                ));
            }
        }
        Ok(())
    }

    fn empty(feature_type: FeatureType, window: (u32, u32)) -> Cascade {
        Cascade {
            feature_type,
            window,
            stages: Vec::new(),
            trees: Vec::new(),
            nodes: Vec::new(),
            leaves: Vec::new(),
            subsets: Vec::new(),
            haar_features: Vec::new(),
            lbp_features: Vec::new(),
        }
    }

    /// The largest number of nodes in one tree (1: every weak classifier is a stump).
    pub fn max_tree_nodes(&self) -> u32 {
        self.trees.iter().map(|t| t.node_count).max().unwrap_or(0)
    }

    /// Tree `t` as a root and one child split, or `None` when it is not shaped so.
    pub fn two_split(&self, t: &WeakTree) -> Option<TwoSplit> {
        if t.node_count != 2 {
            return None;
        }
        let root = self.nodes[t.first_node as usize];
        let child = self.nodes[t.first_node as usize + 1];
        let leaf = |i: i32| self.leaves[(t.first_leaf as i32 - i) as usize];
        let (child_on_left, root_leaf) = match (root.left, root.right) {
            (1, r) if r <= 0 => (true, leaf(r)),
            (l, 1) if l <= 0 => (false, leaf(l)),
            _ => return None,
        };
        if child.left > 0 || child.right > 0 {
            return None;
        }
        Some(TwoSplit {
            root,
            child,
            child_on_left,
            root_leaf,
            child_left: leaf(child.left),
            child_right: leaf(child.right),
        })
    }

    /// The rectangle a window's variance is normalised over: the window less a 1-pixel
    /// border, as OpenCV's `HaarEvaluator` takes it.
    pub fn norm_rect(&self) -> WinRect {
        let (w, h) = (self.window.0 as i32, self.window.1 as i32);
        WinRect {
            x: 1,
            y: 1,
            w: w - 2,
            h: h - 2,
        }
    }

    pub fn has_tilted_features(&self) -> bool {
        self.haar_features.iter().any(|f| f.tilted)
    }
}

struct Parser<'a, 'input> {
    doc: &'a roxmltree::Document<'input>,
    path: &'a Path,
}

type XNode<'a, 'input> = roxmltree::Node<'a, 'input>;

impl<'a, 'input> Parser<'a, 'input> {
    fn err(&self, node: XNode, message: &str) -> CascadeError {
        CascadeError::Format {
            path: self.path.to_path_buf(),
            line: self.doc.text_pos_at(node.range().start).row,
            message: message.to_string(),
        }
    }

    fn elements(&self, node: XNode<'a, 'input>) -> impl Iterator<Item = XNode<'a, 'input>> {
        node.children().filter(|c| c.is_element())
    }

    fn child(&self, node: XNode<'a, 'input>, name: &str) -> Option<XNode<'a, 'input>> {
        self.elements(node).find(|c| c.tag_name().name() == name)
    }

    fn need(&self, node: XNode<'a, 'input>, name: &str) -> Result<XNode<'a, 'input>, CascadeError> {
        self.child(node, name).ok_or_else(|| {
            self.err(
                node,
                &format!("<{}> lacks <{name}>", node.tag_name().name()),
            )
        })
    }

    /// The whitespace-separated words of an element's text (comments skipped).
    fn words(&self, node: XNode<'a, 'input>) -> Vec<&'a str> {
        node.children()
            .filter(|c| c.is_text())
            .filter_map(|c| c.text())
            .flat_map(|t| t.split_whitespace())
            .collect()
    }

    fn numbers<T: std::str::FromStr>(
        &self,
        node: XNode<'a, 'input>,
        what: &str,
    ) -> Result<Vec<T>, CascadeError> {
        self.words(node)
            .into_iter()
            .map(|w| {
                w.parse::<T>()
                    .map_err(|_| self.err(node, &format!("`{w}` in {what} is not a valid number")))
            })
            .collect()
    }

    fn number<T: std::str::FromStr>(
        &self,
        node: XNode<'a, 'input>,
        name: &str,
    ) -> Result<T, CascadeError> {
        let n = self.need(node, name)?;
        let v = self.numbers::<T>(n, &format!("<{name}>"))?;
        match v.as_slice() {
            [_] => Ok(v.into_iter().next().expect("one value")),
            _ => Err(self.err(n, &format!("<{name}> must hold one number"))),
        }
    }

    fn text(&self, node: XNode<'a, 'input>, name: &str) -> Result<String, CascadeError> {
        Ok(self.words(self.need(node, name)?).join(" "))
    }

    fn items(&self, node: XNode<'a, 'input>) -> Vec<XNode<'a, 'input>> {
        self.elements(node)
            .filter(|c| c.tag_name().name() == "_")
            .collect()
    }

    fn rect(
        &self,
        node: XNode<'a, 'input>,
        with_weight: bool,
    ) -> Result<(WinRect, f32), CascadeError> {
        let v: Vec<f64> = self.numbers(node, "a rectangle")?;
        let n = if with_weight { 5 } else { 4 };
        if v.len() != n {
            return Err(self.err(
                node,
                &format!("a rectangle needs {n} numbers, found {}", v.len()),
            ));
        }
        if v[..4].iter().any(|x| x.fract() != 0.0 || x.abs() > 1e6) {
            return Err(self.err(node, "rectangle coordinates must be whole numbers"));
        }
        let r = WinRect {
            x: v[0] as i32,
            y: v[1] as i32,
            w: v[2] as i32,
            h: v[3] as i32,
        };
        Ok((r, if with_weight { v[4] as f32 } else { 0.0 }))
    }

    /// A Haar feature: `<rects>` of one to three `x y w h weight`, optional `<tilted>`.
    /// `drop_negligible` mimics OpenCV's 1.x converter, which drops a third rectangle of
    /// negligible weight.
    fn haar_feature(
        &self,
        f: XNode<'a, 'input>,
        drop_negligible: bool,
    ) -> Result<HaarFeature, CascadeError> {
        let rects = self.items(self.need(f, "rects")?);
        if rects.is_empty() || rects.len() > 3 {
            return Err(self.err(f, "a Haar feature needs one to three rectangles"));
        }
        let mut hf = HaarFeature::default();
        for (k, r) in rects.into_iter().enumerate() {
            hf.rects[k] = self.rect(r, true)?;
            if drop_negligible && k >= 2 && hf.rects[k].1.abs() < f32::EPSILON {
                hf.rects[k].1 = 0.0;
            }
        }
        if let Some(t) = self.child(f, "tilted") {
            hf.tilted = self
                .numbers::<i32>(t, "<tilted>")?
                .first()
                .copied()
                .unwrap_or(0)
                != 0;
        }
        Ok(hf)
    }

    fn new_format(&self, top: XNode<'a, 'input>) -> Result<Cascade, CascadeError> {
        let stage_type = self.text(top, "stageType")?;
        if stage_type != "BOOST" {
            return Err(self.err(top, &format!("stage type `{stage_type}` is not BOOST")));
        }
        let feature_type = match self.text(top, "featureType")?.as_str() {
            "HAAR" => FeatureType::Haar,
            "LBP" => FeatureType::Lbp,
            other => {
                return Err(self.err(
                    top,
                    &format!("feature type `{other}` is not supported (HAAR or LBP)"),
                ))
            }
        };
        let width: u32 = self.number(top, "width")?;
        let height: u32 = self.number(top, "height")?;
        let params = self.need(top, "featureParams")?;
        let categories: i32 = self.number(params, "maxCatCount")?;
        let lbp = feature_type == FeatureType::Lbp;
        if lbp != (categories > 0) {
            return Err(self.err(params, "maxCatCount must be 256 for LBP and 0 for HAAR"));
        }
        if lbp && categories != 256 {
            return Err(self.err(params, "LBP cascades must have 256 categories"));
        }
        let node_step = if lbp { 3 + 8 } else { 4 };
        let mut c = Cascade::empty(feature_type, (width, height));
        for stage in self.items(self.need(top, "stages")?) {
            // OpenCV reads numbers as doubles and narrows them to float.
            let threshold = self.number::<f64>(stage, "stageThreshold")? as f32;
            let weaks = self.items(self.need(stage, "weakClassifiers")?);
            if weaks.is_empty() {
                return Err(self.err(stage, "a stage has no weak classifiers"));
            }
            c.stages.push(Stage {
                first_tree: c.trees.len() as u32,
                tree_count: weaks.len() as u32,
                threshold: threshold - 1e-5,
            });
            for weak in weaks {
                let nodes_el = self.need(weak, "internalNodes")?;
                let words = self.words(nodes_el);
                if words.is_empty() || !words.len().is_multiple_of(node_step) {
                    return Err(self.err(
                        nodes_el,
                        &format!("internalNodes must hold groups of {node_step} numbers"),
                    ));
                }
                let leaves: Vec<f32> = self
                    .numbers::<f64>(self.need(weak, "leafValues")?, "leafValues")?
                    .into_iter()
                    .map(|v| v as f32)
                    .collect();
                let node_count = (words.len() / node_step) as u32;
                if leaves.len() != node_count as usize + 1 {
                    return Err(self.err(
                        weak,
                        &format!(
                            "{node_count} nodes need {} leaves, found {}",
                            node_count + 1,
                            leaves.len()
                        ),
                    ));
                }
                c.trees.push(WeakTree {
                    first_node: c.nodes.len() as u32,
                    node_count,
                    first_leaf: c.leaves.len() as u32,
                });
                let int = |w: &str| -> Result<i32, CascadeError> {
                    w.parse::<i32>().map_err(|_| {
                        self.err(
                            nodes_el,
                            &format!("`{w}` in internalNodes is not a whole number"),
                        )
                    })
                };
                for g in words.chunks_exact(node_step) {
                    let feature = int(g[2])?;
                    if feature < 0 {
                        return Err(self.err(nodes_el, "a negative feature index"));
                    }
                    let threshold = if lbp {
                        for w in &g[3..] {
                            c.subsets.push(int(w)?);
                        }
                        0.0
                    } else {
                        g[3].parse::<f64>().map_err(|_| {
                            self.err(
                                nodes_el,
                                &format!("`{}` in internalNodes is not a number", g[3]),
                            )
                        })? as f32
                    };
                    c.nodes.push(Node {
                        feature: feature as u32,
                        threshold,
                        left: int(g[0])?,
                        right: int(g[1])?,
                    });
                }
                c.leaves.extend(leaves);
            }
        }
        for f in self.items(self.need(top, "features")?) {
            if lbp {
                c.lbp_features
                    .push(self.rect(self.need(f, "rect")?, false)?.0);
            } else {
                c.haar_features.push(self.haar_feature(f, false)?);
            }
        }
        Ok(c)
    }

    /// The OpenCV 1.x layout, translated as OpenCV's `haar_cvt::convert` does.
    fn old_format(&self, top: XNode<'a, 'input>) -> Result<Cascade, CascadeError> {
        let size_el = self.need(top, "size")?;
        let size: Vec<u32> = self.numbers(size_el, "<size>")?;
        if size.len() != 2 {
            return Err(self.err(size_el, "<size> must hold width and height"));
        }
        let mut c = Cascade::empty(FeatureType::Haar, (size[0], size[1]));
        for stage in self.items(self.need(top, "stages")?) {
            // OpenCV reads the stage threshold as a double, stores it as a float.
            let threshold: f64 = self.number(stage, "stage_threshold")?;
            let trees = self.items(self.need(stage, "trees")?);
            if trees.is_empty() {
                return Err(self.err(stage, "a stage has no trees"));
            }
            c.stages.push(Stage {
                first_tree: c.trees.len() as u32,
                tree_count: trees.len() as u32,
                threshold: threshold as f32 - 1e-5,
            });
            for tree in trees {
                let nodes = self.items(tree);
                if nodes.is_empty() {
                    return Err(self.err(tree, "a tree has no nodes"));
                }
                let first_node = c.nodes.len() as u32;
                let first_leaf = c.leaves.len() as u32;
                let mut n_leaves = 0i32;
                for node in &nodes {
                    let feature_el = self.need(*node, "feature")?;
                    let hf = self.haar_feature(feature_el, true)?;
                    let threshold = self.number::<f64>(*node, "threshold")? as f32;
                    let mut branch = |val: &str, next: &str| -> Result<i32, CascadeError> {
                        if self.child(*node, val).is_some() {
                            let v = self.number::<f64>(*node, val)? as f32;
                            c.leaves.push(v);
                            n_leaves += 1;
                            Ok(-(n_leaves - 1))
                        } else {
                            self.number::<i32>(*node, next)
                        }
                    };
                    let left = branch("left_val", "left_node")?;
                    let right = branch("right_val", "right_node")?;
                    c.nodes.push(Node {
                        feature: c.haar_features.len() as u32,
                        threshold,
                        left,
                        right,
                    });
                    c.haar_features.push(hf);
                }
                let node_count = nodes.len() as u32;
                if n_leaves != node_count as i32 + 1 {
                    return Err(self.err(tree, "a tree must have one leaf more than it has nodes"));
                }
                c.trees.push(WeakTree {
                    first_node,
                    node_count,
                    first_leaf,
                });
            }
        }
        Ok(c)
    }
}
