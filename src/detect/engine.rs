//! Running an ONNX model: ONNX Runtime (loaded at run time from the `onnxruntime` wheel's
//! library) when one is found, the pure-Rust `tract` otherwise.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use anyhow::{Context as _, Result, anyhow, bail};
use tract_onnx::prelude::Framework as _;

/// Which inference engine to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum EngineChoice {
    /// ONNX Runtime when its library is found, tract otherwise.
    #[default]
    Auto,
    /// ONNX Runtime or an error.
    Ort,
    /// tract (pure Rust, slower).
    Tract,
}

/// One output tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// Output name in the model.
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub data: Vec<f32>,
}

impl Output {
    /// The shape without leading 1s (`[1, 84, 8400]` → `[84, 8400]`).
    pub fn squeezed_shape(&self) -> Vec<usize> {
        let first = self
            .shape
            .iter()
            .position(|&d| d != 1)
            .unwrap_or(self.shape.len());
        self.shape.get(first..).unwrap_or_default().to_vec()
    }
}

enum Inner {
    Ort(Box<ort::session::Session>),
    Tract(std::sync::Arc<tract_onnx::prelude::TypedRunnableModel>),
}

/// An ONNX model ready to run on one fixed input shape.
pub struct Model {
    inner: Inner,
    path: PathBuf,
    /// The input tensor's shape (batch 1), as the model declares it or as given for dynamic
    /// dimensions.
    pub input_shape: Vec<usize>,
    /// `metadata_props` of the model (Ultralytics exports keep `names`, `imgsz`, `stride`).
    pub metadata: BTreeMap<String, String>,
    /// "ONNX Runtime 1.32.0 (/path/libonnxruntime.so)" or "tract 0.23 (pure Rust)".
    pub engine: String,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("path", &self.path)
            .field("input_shape", &self.input_shape)
            .field("engine", &self.engine)
            .finish_non_exhaustive()
    }
}

/// What the file says about itself, read without building an engine.
struct Header {
    input_dims: Vec<Option<usize>>,
    metadata: BTreeMap<String, String>,
}

fn read_header(path: &Path) -> Result<Header> {
    use tract_onnx::pb::tensor_shape_proto::dimension::Value as Dim;
    use tract_onnx::pb::type_proto::Value as Type;
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let proto = tract_onnx::onnx()
        .proto_model_for_read(&mut bytes.as_slice())
        .map_err(|e| anyhow!("{} is not an ONNX model: {e}", path.display()))?;
    let graph = proto
        .graph
        .as_ref()
        .ok_or_else(|| anyhow!("{} is not an ONNX model: it has no graph", path.display()))?;
    let initializers: std::collections::HashSet<&str> =
        graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let input = graph
        .input
        .iter()
        .find(|i| !initializers.contains(i.name.as_str()))
        .ok_or_else(|| anyhow!("{}: the model has no input", path.display()))?;
    let input_dims = match input.r#type.as_ref().and_then(|t| t.value.as_ref()) {
        Some(Type::TensorType(t)) => t
            .shape
            .as_ref()
            .map(|s| {
                s.dim
                    .iter()
                    .map(|d| match d.value {
                        Some(Dim::DimValue(v)) if v > 0 => usize::try_from(v).ok(),
                        _ => None,
                    })
                    .collect()
            })
            .unwrap_or_default(),
        _ => bail!("{}: input {:?} is not a tensor", path.display(), input.name),
    };
    let metadata = proto
        .metadata_props
        .iter()
        .map(|e| (e.key.clone(), e.value.clone()))
        .collect();
    Ok(Header {
        input_dims,
        metadata,
    })
}

/// Where the ONNX Runtime library was looked for and what was found; loaded once per process.
static ORT: OnceLock<Result<(ort::environment::Environment, String), String>> = OnceLock::new();
static ORT_INIT: Mutex<()> = Mutex::new(());

/// The library file names ONNX Runtime ships as.
fn is_ort_library(name: &str) -> bool {
    name == "libonnxruntime.so" || name.starts_with("libonnxruntime.so.1")
}

fn find_in_capi(site_packages: &Path) -> Option<PathBuf> {
    let capi = site_packages.join("onnxruntime").join("capi");
    let mut found: Vec<PathBuf> = std::fs::read_dir(&capi)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(is_ort_library)
        })
        .collect();
    found.sort();
    found.pop()
}

/// `…/lib/python3.*/site-packages` folders under `prefix`.
fn site_packages_under(prefix: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(prefix.join("lib")) else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("python3"))
        })
        .flat_map(|p| [p.join("site-packages"), p.join("dist-packages")])
        .collect()
}

/// The places searched for `libonnxruntime.so`, in order: `ORT_DYLIB_PATH`; the active virtual
/// environment; `DESKRANGE_ORT_VENV`; `~/.local`; the project's tool venvs under
/// `~/.cache/deskrange/py`; pyenv versions; `/usr/local` and `/usr`; finally `python3 -c "import
/// onnxruntime"`.
pub fn find_ort_library() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!("ORT_DYLIB_PATH={} is not a file", p.display()))
        };
    }
    let home = std::env::var_os("HOME").map(PathBuf::from);
    let mut prefixes: Vec<PathBuf> = Vec::new();
    for var in ["VIRTUAL_ENV", "DESKRANGE_ORT_VENV", "CONDA_PREFIX"] {
        if let Some(p) = std::env::var_os(var) {
            prefixes.push(PathBuf::from(p));
        }
    }
    if let Some(home) = &home {
        prefixes.push(home.join(".local"));
        for dir in [
            home.join(".cache/deskrange/py"),
            home.join(".pyenv/versions"),
        ] {
            if let Ok(entries) = std::fs::read_dir(&dir) {
                let mut found: Vec<PathBuf> =
                    entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
                found.sort();
                prefixes.extend(found);
            }
        }
    }
    prefixes.push(PathBuf::from("/usr/local"));
    prefixes.push(PathBuf::from("/usr"));
    for prefix in &prefixes {
        for sp in site_packages_under(prefix) {
            if let Some(lib) = find_in_capi(&sp) {
                return Ok(lib);
            }
        }
    }
    let python = std::process::Command::new("python3")
        .args([
            "-c",
            "import onnxruntime, os; print(os.path.dirname(os.path.dirname(onnxruntime.__file__)))",
        ])
        .stderr(std::process::Stdio::null())
        .output();
    if let Ok(out) = python
        && out.status.success()
    {
        let sp = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
        if let Some(lib) = find_in_capi(&sp) {
            return Ok(lib);
        }
    }
    Err(
        "no ONNX Runtime library found (pip install onnxruntime, or set ORT_DYLIB_PATH to \
         libonnxruntime.so)"
            .to_owned(),
    )
}

fn ort_environment() -> Result<&'static (ort::environment::Environment, String), String> {
    let _guard = ORT_INIT
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    ORT.get_or_init(|| {
        let lib = find_ort_library()?;
        let env = ort::init_from(&lib)
            .map_err(|e| format!("loading ONNX Runtime from {}: {e}", lib.display()))?
            .with_name("deskrange")
            .with_telemetry(false)
            .build()
            .map_err(|e| format!("starting ONNX Runtime from {}: {e}", lib.display()))?;
        let version = lib
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("libonnxruntime.so."))
            .unwrap_or("")
            .to_owned();
        Ok((env, format!("ONNX Runtime {version} ({})", lib.display())))
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// Whether ONNX Runtime can be used in this process, and if so which one.
pub fn ort_status() -> Result<String, String> {
    ort_environment().map(|(_, name)| name.clone())
}

impl Model {
    /// Load `path` for inference on one frame at a time. Dynamic input dimensions take
    /// `default_hw` (height and width) and batch 1.
    ///
    /// # Errors
    /// A missing file, a file that is not ONNX, an input that is not a rank-4 tensor, or an
    /// engine that cannot load or optimise the model.
    pub fn load(path: &Path, choice: EngineChoice, default_hw: [usize; 2]) -> Result<Self> {
        let header = read_header(path)?;
        if header.input_dims.len() != 4 {
            bail!(
                "{}: expected one image input of rank 4 (NCHW or NHWC), found rank {}",
                path.display(),
                header.input_dims.len()
            );
        }
        // NHWC when the last dimension is 3, NCHW otherwise; dynamic H and W take default_hw.
        let nhwc = header.input_dims.get(3) == Some(&Some(3));
        let (h_axis, w_axis) = if nhwc { (1, 2) } else { (2, 3) };
        let input_shape: Vec<usize> = header
            .input_dims
            .iter()
            .enumerate()
            .map(|(axis, d)| match (axis, d) {
                (_, Some(v)) => *v,
                (0, None) => 1,
                (a, None) if a == h_axis => default_hw[0],
                (a, None) if a == w_axis => default_hw[1],
                _ => 3,
            })
            .collect();
        let ort = match choice {
            EngineChoice::Tract => None,
            EngineChoice::Ort => Some(ort_environment().map_err(|e| anyhow!(e))?),
            EngineChoice::Auto => ort_environment().ok(),
        };
        let (inner, engine) = if let Some((env, name)) = ort {
            let refuse = |e: &dyn std::fmt::Display| {
                anyhow!("{}: ONNX Runtime cannot load it: {e}", path.display())
            };
            let builder = ort::session::Session::builder(env).map_err(|e| refuse(&e))?;
            let mut builder = builder.with_intra_threads(2).map_err(|e| refuse(&e))?;
            let session = builder.commit_from_file(path).map_err(|e| refuse(&e))?;
            (Inner::Ort(Box::new(session)), name.clone())
        } else {
            let fact = tract_onnx::prelude::InferenceFact::dt_shape(
                tract_onnx::prelude::DatumType::F32,
                input_shape.clone(),
            );
            let model = tract_onnx::onnx()
                .with_ignore_output_shapes(true)
                .with_ignore_value_info(true)
                .model_for_path(path)
                .and_then(|m| m.with_input_fact(0, fact))
                .and_then(tract_onnx::prelude::InferenceModelExt::into_optimized)
                .and_then(tract_onnx::prelude::IntoRunnable::into_runnable)
                .map_err(|e| anyhow!("{}: tract cannot load it: {e:#}", path.display()))?;
            (Inner::Tract(model), "tract 0.23 (pure Rust)".to_owned())
        };
        Ok(Self {
            inner,
            path: path.to_path_buf(),
            input_shape,
            metadata: header.metadata,
            engine,
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the input is NHWC (`[1, H, W, 3]`) rather than NCHW.
    pub fn is_nhwc(&self) -> bool {
        self.input_shape.get(3) == Some(&3)
    }

    /// Input height and width.
    pub fn input_hw(&self) -> [usize; 2] {
        let dims = |a: usize, b: usize| {
            [
                self.input_shape.get(a).copied().unwrap_or(0),
                self.input_shape.get(b).copied().unwrap_or(0),
            ]
        };
        if self.is_nhwc() {
            dims(1, 2)
        } else {
            dims(2, 3)
        }
    }

    /// Run on one input tensor of [`Self::input_shape`].
    ///
    /// # Errors
    /// A wrong input length, or the engine's error.
    pub fn run(&mut self, input: Vec<f32>) -> Result<Vec<Output>> {
        let expected: usize = self.input_shape.iter().product();
        if input.len() != expected {
            bail!(
                "input has {} values, the model takes {:?} = {expected}",
                input.len(),
                self.input_shape
            );
        }
        match &mut self.inner {
            Inner::Ort(session) => {
                let tensor = ort::value::Tensor::from_array((self.input_shape.clone(), input))
                    .map_err(|e| anyhow!("building the input tensor: {e}"))?;
                let names: Vec<String> = session
                    .outputs()
                    .iter()
                    .map(|o| o.name().to_owned())
                    .collect();
                let outputs = session
                    .run(ort::inputs![tensor])
                    .map_err(|e| anyhow!("ONNX Runtime: {e}"))?;
                names
                    .into_iter()
                    .map(|name| {
                        let value = outputs
                            .get(&name)
                            .ok_or_else(|| anyhow!("output {name:?} missing"))?;
                        let (shape, data) = value
                            .try_extract_tensor::<f32>()
                            .map_err(|e| anyhow!("output {name:?}: {e}"))?;
                        let shape = shape
                            .iter()
                            .map(|&d| usize::try_from(d))
                            .collect::<Result<Vec<_>, _>>()
                            .map_err(|_| anyhow!("output {name:?} has a negative dimension"))?;
                        Ok(Output {
                            name,
                            shape,
                            data: data.to_vec(),
                        })
                    })
                    .collect()
            }
            Inner::Tract(model) => {
                let tensor = tract_onnx::prelude::Tensor::from_shape(&self.input_shape, &input)
                    .map_err(|e| anyhow!("building the input tensor: {e}"))?;
                let outputs = model
                    .run(std::iter::once(tensor.into()).collect())
                    .map_err(|e| anyhow!("tract: {e:#}"))?;
                let names: Vec<String> = model
                    .model()
                    .output_outlets()
                    .map_err(|e| anyhow!("tract: {e}"))?
                    .iter()
                    .map(|o| model.model().node(o.node).name.clone())
                    .collect();
                outputs
                    .iter()
                    .enumerate()
                    .map(|(i, t)| {
                        let view = t
                            .to_plain_array_view::<f32>()
                            .map_err(|e| anyhow!("output {i}: {e}"))?;
                        Ok(Output {
                            name: names
                                .get(i)
                                .cloned()
                                .unwrap_or_else(|| format!("output{i}")),
                            shape: view.shape().to_vec(),
                            data: view.iter().copied().collect(),
                        })
                    })
                    .collect()
            }
        }
    }
}
