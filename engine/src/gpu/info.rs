//! What `uvo info` reports: adapter, backend, driver, limits and features.

use super::Gpu;
use serde::Serialize;

#[derive(Serialize)]
pub struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    pub vendor: u32,
    pub device: u32,
    pub limits: wgpu::Limits,
    pub features: Vec<String>,
}

pub fn device_type_name(t: wgpu::DeviceType) -> &'static str {
    match t {
        wgpu::DeviceType::DiscreteGpu => "discrete",
        wgpu::DeviceType::IntegratedGpu => "integrated",
        wgpu::DeviceType::VirtualGpu => "virtual",
        wgpu::DeviceType::Cpu => "cpu",
        wgpu::DeviceType::Other => "other",
    }
}

impl AdapterReport {
    pub fn of(gpu: &Gpu) -> Self {
        let i = &gpu.info;
        AdapterReport {
            name: i.name.clone(),
            backend: i.backend.to_str().to_string(),
            device_type: device_type_name(i.device_type).to_string(),
            driver: i.driver.clone(),
            driver_info: i.driver_info.clone(),
            vendor: i.vendor,
            device: i.device,
            limits: gpu.limits.clone(),
            features: gpu
                .adapter
                .features()
                .iter_names()
                .map(|(n, _)| n.to_string())
                .collect(),
        }
    }

    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("adapter      {}\n", self.name));
        s.push_str(&format!("backend      {}\n", self.backend));
        s.push_str(&format!("device type  {}\n", self.device_type));
        s.push_str(&format!(
            "driver       {} ({})\n",
            self.driver, self.driver_info
        ));
        s.push_str(&format!(
            "vendor/dev   {:#06x}/{:#06x}\n",
            self.vendor, self.device
        ));
        s.push_str("limits\n");
        if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(&self.limits) {
            for (k, v) in m {
                s.push_str(&format!("  {k:<48} {v}\n"));
            }
        }
        s.push_str(&format!("features     {}\n", self.features.join(", ")));
        s
    }
}
