# The vermont25 houses in summer: the same 25 houses, devices and band, in a cooling season.
# The heat pumps cool (hvac in [-1, 0], CityLearn's sign); sized by CityLearn over July-August.
# Train on July, test on August.
name: vermont25_summer
dataset: vt_chittenden_county_neighborhood
comfort_band_c: [20.0, 24.0]
hvac_mode: cooling
periods:
  train: {start: "07-01", days: 31}
  test: {start: "08-01", days: 31}
buildings:
  - {id: "112208", floor_area_m2: 306.7, battery_kwh: 21.6, battery_kw: 21.6, pv_kw: 8.05}
  - {id: "147002", floor_area_m2: 202.2, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 4.84}
  - {id: "223581", floor_area_m2: 157.0, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 3.45}
  - {id: "199613", floor_area_m2: 306.7, battery_kwh: 16.2, battery_kw: 16.2, pv_kw: 8.05}
  - {id: "20199", floor_area_m2: 306.7, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 8.05}
  - {id: "216895", floor_area_m2: 113.4, battery_kwh: 13.2, battery_kw: 13.2, pv_kw: 2.11}
  - {id: "179247", floor_area_m2: 157.0, battery_kwh: 16.0, battery_kw: 16.0, pv_kw: 3.45}
  - {id: "245723", floor_area_m2: 157.0, battery_kwh: 21.0, battery_kw: 21.0, pv_kw: 3.45}
  - {id: "411001", floor_area_m2: 157.0, battery_kwh: 13.5, battery_kw: 13.5, pv_kw: 3.45}
  - {id: "319918", floor_area_m2: 113.4, battery_kwh: 13.2, battery_kw: 13.2, pv_kw: 2.11}
  - {id: "376570", floor_area_m2: 202.2, battery_kwh: 16.2, battery_kw: 16.2, pv_kw: 4.84}
  - {id: "408344", floor_area_m2: 202.2, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 4.84}
  - {id: "409896", floor_area_m2: 247.3, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 6.22}
  - {id: "247942", floor_area_m2: 202.2, battery_kwh: 10.0, battery_kw: 10.0, pv_kw: 4.84}
  - {id: "425540", floor_area_m2: 202.2, battery_kwh: 14.0, battery_kw: 14.0, pv_kw: 4.84}
  - {id: "4421", floor_area_m2: 247.3, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 6.22}
  - {id: "460412", floor_area_m2: 306.7, battery_kwh: 8.0, battery_kw: 8.0, pv_kw: 8.05}
  - {id: "467125", floor_area_m2: 202.2, battery_kwh: 14.8, battery_kw: 14.8, pv_kw: 4.84}
  - {id: "481052", floor_area_m2: 202.2, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 4.84}
  - {id: "485614", floor_area_m2: 82.2, battery_kwh: 24.5, battery_kw: 24.5, pv_kw: 1.15}
  - {id: "498771", floor_area_m2: 157.0, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 3.45}
  - {id: "525859", floor_area_m2: 113.4, battery_kwh: 10.0, battery_kw: 10.0, pv_kw: 2.11}
  - {id: "538628", floor_area_m2: 157.0, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 3.45}
  - {id: "76701", floor_area_m2: 113.4, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 2.11}
  - {id: "88386", floor_area_m2: 113.4, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 2.11}
