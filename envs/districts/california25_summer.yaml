# The california25 houses in summer: train on July, test on August. Cool nights still need
# heating, so the heat pumps do both here too (hvac in [-1, 1]).
# Device sizes: the dataset holds no floor area, only each house's PV roof area (schema.json
# `pv.autosize_attributes.roof_area`), written here as `floor_area_m2`; PV and battery come from
# coordbench's floor-area rule (docs/districts.md, "Devices sized from the floor area"); the heat
# pumps are CityLearn's autosized ones, sized over the span of the periods.
name: california25_summer
dataset: ca_alameda_county_neighborhood
comfort_band_c: [20.0, 24.0]
hvac_mode: both
heating_design_c: 3.3  # the dataset weather's 99.6 % dry-bulb (0.4 % of hours colder)
cooling_design_c: 25.6  # its 0.4 % dry-bulb
periods:
  train: {start: "07-01", days: 31}
  test: {start: "08-01", days: 31}
buildings:
  - {id: "102040", floor_area_m2: 113.0}
  - {id: "103125", floor_area_m2: 87.8}
  - {id: "103603", floor_area_m2: 226.0}
  - {id: "11487", floor_area_m2: 126.7}
  - {id: "119318", floor_area_m2: 235.4}
  - {id: "122940", floor_area_m2: 126.7}
  - {id: "123460", floor_area_m2: 126.7}
  - {id: "125351", floor_area_m2: 87.8}
  - {id: "135700", floor_area_m2: 116.8}
  - {id: "136749", floor_area_m2: 342.9}
  - {id: "139908", floor_area_m2: 175.5}
  - {id: "146210", floor_area_m2: 336.4}
  - {id: "149402", floor_area_m2: 175.5}
  - {id: "159251", floor_area_m2: 126.7}
  - {id: "163360", floor_area_m2: 91.9}
  - {id: "164698", floor_area_m2: 156.6}
  - {id: "16597", floor_area_m2: 102.7}
  - {id: "174340", floor_area_m2: 175.5}
  - {id: "174488", floor_area_m2: 156.6}
  - {id: "177474", floor_area_m2: 63.4}
  - {id: "185734", floor_area_m2: 156.6}
  - {id: "201841", floor_area_m2: 235.4}
  - {id: "210179", floor_area_m2: 156.6}
  - {id: "221347", floor_area_m2: 156.6}
  - {id: "230010", floor_area_m2: 285.8}
